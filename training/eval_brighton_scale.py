"""Feasibility check on the Brighton Beach photos (evaluation only, never training data): each
photo and the orthophoto are brought to the same ground sample distance (default 0.5 m/px, the
orthophoto's), the photo is tried at 0/90/180/270 degrees, both go through the network in a
224 x 224 canvas (grey by default, --pad), and mutual nearest neighbours + OpenCV similarity RANSAC (3 px) map the
photo centre onto the orthophoto; the error against ground_truth.csv is printed. With --sift the
same is done with OpenCV SIFT (no canvas) as the classical reference.

    python training/eval_brighton_scale.py --ckpt training/runs/ship_v4/last.pt [--gsd 0.5]
    python training/eval_brighton_scale.py --sift
"""
import argparse
import csv
import os
import sys

import cv2
import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from skyloc_train.features import extract, load_net  # noqa: E402

PHOTO_GSD_M = 0.0171  # 40 m relative altitude / 2340 px focal length (brighton-beach/README.md)
ORTHO_GSD_M = 0.5002
S = 224


PAD = [128]


def canvas(img):
    c = np.full((S, S, 3), PAD[0], np.uint8)
    h, w = min(img.shape[0], S), min(img.shape[1], S)
    oy, ox = (S - h) // 2, (S - w) // 2
    c[oy:oy + h, ox:ox + w] = img[:h, :w]
    return c, ox, oy


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt")
    ap.add_argument("--sift", action="store_true")
    ap.add_argument("--gsd", type=float, default=0.5)
    ap.add_argument("--pad", type=int, default=128, help="canvas grey level around the images (training pads black, 0)")
    ap.add_argument("--data", default=os.environ.get("SKYLOC_DATA", os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")))
    a = ap.parse_args()
    torch.set_num_threads(1)
    PAD[0] = a.pad
    root = os.path.join(a.data, "brighton-beach")
    ortho = cv2.cvtColor(cv2.imread(os.path.join(root, "reference", "orthophoto.png")), cv2.COLOR_BGR2RGB)
    sc = ORTHO_GSD_M / a.gsd
    O = cv2.resize(ortho, None, fx=sc, fy=sc, interpolation=cv2.INTER_AREA if sc < 1 else cv2.INTER_LINEAR)
    net = None if a.sift else load_net(a.ckpt)
    sift = cv2.SIFT_create(2000) if a.sift else None
    if a.sift:
        kO, dO = sift.detectAndCompute(cv2.cvtColor(O, cv2.COLOR_RGB2GRAY), None)
        kO = np.float32([k.pt for k in kO])
        ox0 = oy0 = 0
    else:
        Oc, ox0, oy0 = canvas(O)
        kO, dO, _ = extract(net, Oc, 1024)
    errs = []
    for r in csv.DictReader(open(os.path.join(root, "ground_truth.csv"))):
        im = cv2.cvtColor(cv2.imread(os.path.join(root, "images", r["filename"])), cv2.COLOR_BGR2RGB)
        f = PHOTO_GSD_M / a.gsd
        P = cv2.resize(im, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        best = None
        for k in range(1 if a.sift else 4):
            Pr = np.ascontiguousarray(np.rot90(P, k))
            if a.sift:
                kp, dP = sift.detectAndCompute(cv2.cvtColor(Pr, cv2.COLOR_RGB2GRAY), None)
                if dP is None:
                    continue
                kP = np.float32([q.pt for q in kp])
                px0 = py0 = 0
            else:
                Pc, px0, py0 = canvas(Pr)
                kP, dP, _ = extract(net, Pc, 1024)
            s = dP @ dO.T if not a.sift else -np.linalg.norm(dP[:, None] - dO[None], axis=2)
            i = np.nonzero(s.argmax(0)[s.argmax(1)] == np.arange(len(dP)))[0]
            j = s.argmax(1)[i]
            if len(i) < 4:
                continue
            M, inl = cv2.estimateAffinePartial2D(kP[i].astype(np.float32), kO[j].astype(np.float32), method=cv2.RANSAC, ransacReprojThreshold=3.0)
            if M is None:
                continue
            c = np.array([Pr.shape[1] / 2 - 0.5 + px0, Pr.shape[0] / 2 - 0.5 + py0, 1.0])
            gt = np.array([float(r["ortho_px_x"]) * sc - 0.5 + ox0, float(r["ortho_px_y"]) * sc - 0.5 + oy0])
            e = float(np.linalg.norm(M @ c - gt) * a.gsd)
            n = int(inl.sum())
            if best is None or n > best[0]:
                best = (n, k * 90, e)
        print(r["filename"], "inliers %d rotation %d error %.2f m" % best if best else "no model", flush=True)
        errs.append(best[2] if best else float("inf"))
    print("median error %.2f m; within 5 m: %d of %d" % (float(np.median(errs)), sum(e < 5 for e in errs), len(errs)))


if __name__ == "__main__":
    main()

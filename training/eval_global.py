#!/usr/bin/env python3
"""Global-descriptor retrieval on the held-out places: ours (Swin decoder + NetVLAD, and the
separate small CNN + NetVLAD) against classical baselines, on the same views.

  python training/eval_global.py --swin training/checkpoints/ship_v8/weights.pt:training/checkpoints/ship_v8/glob_v8_l3.pt \
      --cnn cnn_v1=training/runs/globcnn_v1/step2000.pt --cnn cnn_v2=training/runs/globcnn_v2/last.pt \
      --out training/results/global_eval_val.json

Benchmark (train_global.validation_views, seed 7): 2 places per held-out validation pair;
database = the un-rotated view of image A, query = a rotated (0-360°) / rescaled (0.7-1.4) /
photometric view of image B (another date or sensor where the source has one); recall@1/5 =
the query's own place ranked first / in the first five (ties count against it).

Classical baselines (OpenCV, fitted on TRAIN-split views only):
  sift_vlad  SIFT (≤ 500 per view) → VLAD over a 32-word k-means codebook (RootSIFT, residuals,
             intra-normalization, L2; 4096-D) — the hand-crafted ancestor of NetVLAD.
  tiny       16×16 grey thumbnail, zero mean, L2 (the "tiny image" baseline; not rotation invariant).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import cv2
import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from skyloc_train import data as D  # noqa: E402
from skyloc_train.cnn_global import load_cnn_global  # noqa: E402
from skyloc_train.swin_unet import NetVLAD  # noqa: E402
from train_global import SwinFeatures, ViewSampler, embed, recall_from, validation_views  # noqa: E402

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))
VLAD_WORDS = 32
SIFT_PER_VIEW = 500


def swin_fn(spec):
    local, glob = spec.split(":")
    g = torch.load(glob, map_location="cpu", weights_only=False)
    feats = SwinFeatures(local, g["level"])
    head = NetVLAD(g["C"], g["K"], g["dim"])
    head.load_state_dict(g["head"])
    head.eval()
    return lambda x: head(feats(x))


def root_sift(img, sift):
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    _, d = sift.detectAndCompute(grey, None)
    if d is None or len(d) == 0:
        return np.zeros((0, 128), np.float32)
    d = d / (np.abs(d).sum(1, keepdims=True) + 1e-7)
    return np.sqrt(d).astype(np.float32)


def sift_vlad(train_views, views, seed):
    sift = cv2.SIFT_create(nfeatures=SIFT_PER_VIEW)
    pool = np.concatenate([root_sift(v, sift) for v in train_views])
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    cv2.setRNGSeed(seed)
    _, _, words = cv2.kmeans(pool, VLAD_WORDS, None, crit, 3, cv2.KMEANS_PP_CENTERS)
    out = []
    for v in views:
        d = root_sift(v, sift)
        vl = np.zeros((VLAD_WORDS, 128), np.float32)
        if len(d):
            a = ((d[:, None] - words[None]) ** 2).sum(-1).argmin(1)
            for k in range(VLAD_WORDS):
                if (a == k).any():
                    vl[k] = (d[a == k] - words[k]).sum(0)
        vl /= np.linalg.norm(vl, axis=1, keepdims=True) + 1e-12
        out.append(vl.reshape(-1))
    return F.normalize(torch.from_numpy(np.stack(out)), dim=1)


def tiny(views):
    t = [cv2.resize(cv2.cvtColor(v, cv2.COLOR_RGB2GRAY), (16, 16), interpolation=cv2.INTER_AREA)
         .astype(np.float32).reshape(-1) for v in views]
    t = np.stack(t)
    return F.normalize(torch.from_numpy(t - t.mean(1, keepdims=True)), dim=1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--swin", default="", help="LOCAL_CKPT:GLOBAL_CKPT (train_global.py --backbone swin)")
    ap.add_argument("--cnn", action="append", default=[], metavar="NAME=CKPT",
                    help="train_global.py --backbone cnn checkpoint (repeatable)")
    ap.add_argument("--train-views", type=int, default=96, help="x 2 views for the SIFT codebook")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--data", default=None)
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    sources = D.load_sources(D.data_root(a.data))
    split = D.make_split(sources)
    vs_tr = ViewSampler(D.apply_split(sources, split, "train"))
    vs_va = ViewSampler(D.apply_split(sources, split, "val"))
    db, q = validation_views(vs_va.items, vs_va)
    res = {"n_places": len(db), "chance_r1": 1 / len(db), "chance_r5": 5 / len(db), "methods": {}}

    def report(name, gq, gd, t0, extra=None):
        r = recall_from(gq, gd)
        r.update({"dim": int(gd.shape[1]), "seconds": round(time.time() - t0, 1), **(extra or {})})
        res["methods"][name] = r
        print(f"{name:10s} R@1 {100 * r['r1']:5.1f} %  R@5 {100 * r['r5']:5.1f} %  ({r['dim']}-D, {r['seconds']} s)",
              flush=True)

    if a.swin:
        t0 = time.time(); fn = swin_fn(a.swin)
        report("swin", embed(fn, q), embed(fn, db), t0, {"ckpt": a.swin})
    for spec in a.cnn:
        name, path = spec.split("=", 1) if "=" in spec else ("cnn", spec)
        t0 = time.time(); m = load_cnn_global(path)
        report(name, embed(m, q), embed(m, db), t0, {"ckpt": path})
    t0 = time.time()
    rng = np.random.default_rng([a.seed, 7])
    tr = []
    for _ in range(a.train_views // 16):
        for p in rng.choice(len(vs_tr.items), 16):
            r = vs_tr.place(vs_tr.items[p], rng)
            if r is not None:
                A, B, cA, cB = r
                tr += [vs_tr.view(A, None, cA, rng), vs_tr.view(B, None, cB, rng)]
    g = sift_vlad(tr, q + db, a.seed)
    report("sift_vlad", g[:len(q)], g[len(q):], t0, {"codebook_views": len(tr), "words": VLAD_WORDS})
    t0 = time.time(); g = tiny(q + db)
    report("tiny", g[:len(q)], g[len(q):], t0)
    if a.out:
        json.dump(res, open(a.out, "w"), indent=1)
        print("wrote", a.out)


if __name__ == "__main__":
    main()

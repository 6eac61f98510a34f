#!/usr/bin/env python3
"""Local-feature quality on held-out real cross-domain pairs, ours vs OpenCV ORB / SIFT.

  python training/eval_pairs.py --ckpt training/runs/ship_v1/best.pt [--split val|all] [--out results.json]

Sets (validation split from training/skyloc_train/data.make_split, i.e. held out by file):
  akagi-uav-satellite  (UAV winter vs satellite summer, 192 px; GT homography UAV -> sat)
  srif-optical-optical (aerial orthophotos at two dates; GT affine image1 -> image2)
Per pair and method: matches = brute-force mutual nearest neighbours (cross-check);
  correct = |H_gt(pA) - pB| <= 3 px (B pixels); precision = correct / matches;
  RANSAC transform at 5 px (--estimator: homography = cv2.findHomography, the issue's protocol
  and the default; affine = cv2.estimateAffine2D; similarity = cv2.estimateAffinePartial2D —
  the same estimator for every method, --ransac-iters trials at confidence 0.995, default 2000 = findHomography's defaults);
  success = mean corner error of A's four corners under the estimate vs H_gt < 5 px (also
  reported: max-corner variant).
Why the smaller models: RANSAC needs an all-inlier minimal sample, so at an inlier ratio w it
  needs about ln(1 - 0.99) / ln(1 - w^m) trials for m points. At w = 0.02 (our Akagi precision)
  that is 2.9e7 trials for a homography (m = 4), 5.8e5 for an affine map (m = 3) and 1.2e4 for a
  similarity (m = 2); nadir UAV photo vs satellite tile is close to a similarity (rotation,
  scale, shift), and the pipeline's rerank estimates the same low-order models.
Baselines: ORB and SIFT with 2000 features, BF cross-check (Hamming / L2).
Padding (--pad-margin, network pixels, default 6 as the runtime): no method keeps keypoints
  within that margin of black padding (srif image 2, a turned canvas's corners) or of the image
  border. Without it (0) our network's descriptors in flat black
  padding differ only by their position in the crop, so they match the same crop position in
  the other image and form a large, consistent, wrong set that RANSAC prefers: on srif with the
  rotation search 300-900 "inliers" with 0-14 correct. ORB and SIFT find no corners there.
Method `ours_rot` is ours with a test-time rotation search, as the pipeline searches rotations
(the network is trained for near-aligned views; srif pairs are rotated by up to 90 degrees):
image A is turned by k * 360 / N degrees (k < N = --rot-steps, 16: steps of 22.5 degrees) on a
canvas of A's own side, each turn is matched against B, and the turn with the most RANSAC
homography inliers (5 px) is kept; its keypoints are mapped back to A's pixels and scored as
above. The GT is not used to choose.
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

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from skyloc_train import data as D  # noqa: E402
from skyloc_train.features import extract, load_net  # noqa: E402

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))
cv2.setNumThreads(1)
cv2.setRNGSeed(0)


def apply_h(H, p):
    q = np.concatenate([p, np.ones((len(p), 1))], 1) @ H.T
    return q[:, :2] / q[:, 2:3]


def mutual_nn(d1, d2):
    s = d1 @ d2.T
    a = s.argmax(1)
    b = s.argmax(0)
    i = np.nonzero(b[a] == np.arange(len(d1)))[0]
    return i, a[i]


def distances(d1, d2):
    """Descriptor distance matrix: Hamming for packed binary (uint8, ORB), else L2."""
    if d1.dtype == np.uint8:
        b1, b2 = np.unpackbits(d1, axis=1).astype(np.float32), np.unpackbits(d2, axis=1).astype(np.float32)
        return b1 @ (1 - b2).T + (1 - b1) @ b2.T
    d1, d2 = d1.astype(np.float64), d2.astype(np.float64)
    sq = (d1 ** 2).sum(1)[:, None] + (d2 ** 2).sum(1)[None] - 2 * d1 @ d2.T
    return np.sqrt(np.maximum(sq, 0))


def mutual_ratio(d1, d2, ratio):
    """Mutual nearest neighbours that also pass Lowe's ratio test in both directions
    (nearest / second nearest distance < ratio)."""
    D = distances(d1, d2)
    if D.shape[0] < 2 or D.shape[1] < 2:
        return np.zeros(0, int), np.zeros(0, int)
    a, b = D.argmin(1), D.argmin(0)
    i = np.nonzero(b[a] == np.arange(len(d1)))[0]
    j = a[i]
    row = np.sort(D, 1)[:, :2]
    col = np.sort(D, 0)[:2].T
    ok = (row[i, 0] < ratio * row[i, 1]) & (col[j, 0] < ratio * col[j, 1])
    return i[ok], j[ok]


def estimate(kA, kB, estimator, iters):
    """RANSAC fit at 5 px of the chosen model, A pixels -> B pixels: (3x3 or None, inlier mask)."""
    kA, kB = kA.astype(np.float32), kB.astype(np.float32)
    if estimator == "homography":
        return cv2.findHomography(kA, kB, cv2.RANSAC, 5.0, maxIters=iters, confidence=0.995)
    fit = cv2.estimateAffine2D if estimator == "affine" else cv2.estimateAffinePartial2D
    M, inl = fit(kA, kB, method=cv2.RANSAC, ransacReprojThreshold=5.0, maxIters=iters,
                 confidence=0.995, refineIters=10)
    if M is None:
        return None, inl
    return np.vstack([M, [0, 0, 1]]), inl


MIN_POINTS = {"homography": 4, "affine": 3, "similarity": 2}


def score(kA, kB, H_gt, wA, hA, estimator="homography", iters=2000):
    n = len(kA)
    out = {"matches": n, "correct": 0, "precision": 0.0, "success": False, "corner_err": None,
           "corner_err_max": None}
    if n == 0:
        return out
    err = np.linalg.norm(apply_h(H_gt, kA) - kB, axis=1)
    out["correct"] = int((err <= 3).sum())
    out["precision"] = out["correct"] / n
    if n >= max(4, MIN_POINTS[estimator]):
        H, inl = estimate(kA, kB, estimator, iters)
        if H is not None:
            corners = np.array([[0, 0], [wA - 1, 0], [wA - 1, hA - 1], [0, hA - 1]], np.float64)
            ce = np.linalg.norm(apply_h(H, corners) - apply_h(H_gt, corners), axis=1)
            out["corner_err"] = float(ce.mean())
            out["corner_err_max"] = float(ce.max())
            out["success"] = bool(ce.mean() < 5)
            out["inliers"] = int(inl.sum())
    return out


def content(img, padded):
    """1 where the image has content: everywhere, or (an image with black padding) everywhere
    but the near-black (every channel <= 8) regions that touch the image border — padding is
    connected to the border, dark ground inside the image (shadow, water) is not."""
    if not padded:
        return np.ones(img.shape[:2], np.uint8)
    dark = (img.max(-1) <= 8).astype(np.uint8)
    _, lab = cv2.connectedComponents(dark, connectivity=8)
    edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    pad = np.isin(lab, edge[edge > 0])
    return (~pad).astype(np.uint8)


def usable(content_mask, margin_px):
    """Where keypoints may lie: content at least margin_px from padding and from the image
    border (the runtime's rule, `views::VIEW_BORDER_MARGIN_NET_PX`); None when margin_px is 0."""
    if margin_px <= 0:
        return None
    k = 2 * int(round(margin_px)) + 1
    return cv2.erode(content_mask, np.ones((k, k), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)


def classical(name, A, B, ratio=0.0, mA=None, mB=None):
    gA = cv2.cvtColor(A, cv2.COLOR_RGB2GRAY)
    gB = cv2.cvtColor(B, cv2.COLOR_RGB2GRAY)
    if name == "orb":
        det = cv2.ORB_create(2000)
        norm = cv2.NORM_HAMMING
    else:
        det = cv2.SIFT_create(2000)
        norm = cv2.NORM_L2
    ka, da = det.detectAndCompute(gA, mA)
    kb, db = det.detectAndCompute(gB, mB)
    if da is None or db is None or len(ka) == 0 or len(kb) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    if ratio:
        i, j = mutual_ratio(da, db, ratio)
        pa = np.array([ka[x].pt for x in i]).reshape(-1, 2)
        pb = np.array([kb[x].pt for x in j]).reshape(-1, 2)
        return pa, pb
    m = cv2.BFMatcher(norm, crossCheck=True).match(da, db)
    pa = np.array([ka[x.queryIdx].pt for x in m]).reshape(-1, 2)
    pb = np.array([kb[x.trainIdx].pt for x in m]).reshape(-1, 2)
    return pa, pb


def ours_pairs(net, A, B, max_kp, desc="raw", mA=None, mB=None, ratio=0.0):
    """Our matched points (pa in A pixels, pb in B pixels): keypoints outside the usable masks
    mA / mB dropped (None = anywhere), mutual nearest neighbours (+ Lowe's ratio if ratio > 0)."""
    ka, da, _ = extract(net, A, max_kp, desc, mA)
    kb, db, _ = extract(net, B, max_kp, desc, mB)
    if not (len(ka) and len(kb)):
        return np.zeros((0, 2)), np.zeros((0, 2))
    i, j = mutual_ratio(da, db, ratio) if ratio else mutual_nn(da, db)
    return ka[i], kb[j]


def rotated_canvas(A, deg):
    """A turned by `deg` degrees (counter-clockwise, OpenCV) about its centre on a square canvas
    of side max(h, w), corners cropped and the uncovered parts black; returns the image and the
    2x3 map canvas -> A. The canvas keeps A's side so that the network sees every turn at the
    scale it sees A at (a sqrt(2) canvas shrinks the content by 0.71 after the resize to S x S,
    and the network is scale-sensitive: 6 srif pairs, 16 turns: 0.7 vs 13.0 correct/pair)."""
    h, w = A.shape[:2]
    side = max(h, w)
    M = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), deg, 1.0)
    M[:, 2] += [(side - 1) / 2 - (w - 1) / 2, (side - 1) / 2 - (h - 1) / 2]
    img = cv2.warpAffine(A, M, (side, side), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0))
    return img, cv2.invertAffineTransform(M)


def ours_rotation_search(net, A, B, max_kp, desc, steps, cA=None, mB=None, margin_net=0.0):
    """cA: A's content mask (turned with A; None = all content); mB: B's usable mask;
    margin_net: the padding margin in network pixels (0 = keypoints anywhere)."""
    kb, db, _ = extract(net, B, max_kp, desc, mB)
    best = (-1, np.zeros((0, 2)), np.zeros((0, 2)))
    cA = np.ones(A.shape[:2], np.uint8) if cA is None else cA
    for k in range(steps):
        img, back = rotated_canvas(A, 360.0 * k / steps)
        m = None
        if margin_net > 0:
            M = cv2.invertAffineTransform(back)
            c = cv2.warpAffine(cA, M, img.shape[1::-1], flags=cv2.INTER_NEAREST, borderValue=0)
            m = usable(c, margin_net * img.shape[1] / net.cfg.img_size)
        ka, da, _ = extract(net, img, max_kp, desc, m)
        if not len(ka) or not len(kb):
            continue
        i, j = mutual_nn(da, db)
        if len(i) < 4:
            continue
        _, inl = cv2.findHomography(ka[i].astype(np.float32), kb[j].astype(np.float32), cv2.RANSAC, 5.0)
        n = int(inl.sum()) if inl is not None else 0
        if n > best[0]:
            pa = ka[i] @ back[:, :2].T + back[:, 2]
            best = (n, pa, kb[j])
    return best[1], best[2]


def summarize(rows):
    out = {}
    for meth in sorted({r["method"] for r in rows}):
        for s in sorted({r["set"] for r in rows}):
            rr = [r for r in rows if r["method"] == meth and r["set"] == s]
            if not rr:
                continue
            out[f"{s}/{meth}"] = {
                "pairs": len(rr),
                "mean_matches": float(np.mean([r["matches"] for r in rr])),
                "mean_correct": float(np.mean([r["correct"] for r in rr])),
                "median_correct": float(np.median([r["correct"] for r in rr])),
                "precision": float(np.sum([r["correct"] for r in rr]) / max(1, np.sum([r["matches"] for r in rr]))),
                "success": int(np.sum([r["success"] for r in rr])),
                "success_maxcorner": int(np.sum([(r["corner_err_max"] or 1e9) < 5 for r in rr])),
            }
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default=None, help="our model checkpoint (omit: baselines only)")
    ap.add_argument("--split", default="val", choices=["val", "all"])
    ap.add_argument("--sets", default="akagi-uav-satellite,srif-optical-optical")
    ap.add_argument("--srif-size", type=int, default=448, help="network input size for srif images")
    ap.add_argument("--akagi-size", type=int, default=224)
    ap.add_argument("--max-kp", type=int, default=2000)
    ap.add_argument("--desc", default="raw", choices=["raw", "relu"])
    ap.add_argument("--methods", default="ours,ours_rot,orb,sift")
    ap.add_argument("--rot-steps", type=int, default=16, help="turns of image A tried by ours_rot")
    ap.add_argument("--ratio", type=float, default=0.0,
                    help="also require Lowe's ratio test (nearest / second < RATIO, both ways); 0 = plain mutual NN / cross-check")
    ap.add_argument("--pad-margin", type=float, default=6.0,
                    help="no keypoints (any method) within this many network pixels of black padding or the "
                         "image border, as the runtime; 0 = anywhere")
    ap.add_argument("--estimator", default="homography", choices=["homography", "affine", "similarity"],
                    help="transform fitted by RANSAC (5 px) for the success count, for every method")
    ap.add_argument("--ransac-iters", type=int, default=2000)
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--data", default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    sources = D.load_sources(D.data_root(a.data))
    split = D.make_split(sources)
    methods = a.methods.split(",")
    nets = {}
    if a.ckpt and any(m.startswith("ours") for m in methods):
        for S in {a.akagi_size, a.srif_size}:
            nets[S] = load_net(a.ckpt, S)
    else:
        methods = [m for m in methods if not m.startswith("ours")]
    cache = D.ImageCache()
    rows = []
    t0 = time.time()
    for s in a.sets.split(","):
        lst = sources[s]
        if a.split == "val":
            keep = set(split["val"][s])
            lst = [p for p in lst if p.name in keep]
        lst = sorted(lst, key=lambda p: int(p.name))
        if a.limit:
            lst = lst[: a.limit]
        S = a.akagi_size if s.startswith("akagi") else a.srif_size
        for p in lst:
            A, B = cache.rgb(p.a), cache.rgb(p.b)
            cA, cB = content(A, p.pad_a), content(B, p.pad_b)
            mA = usable(cA, a.pad_margin * A.shape[1] / S)
            mB = usable(cB, a.pad_margin * B.shape[1] / S)
            for meth in methods:
                if meth == "ours_rot":
                    pa, pb = ours_rotation_search(nets[S], A, B, a.max_kp, a.desc, a.rot_steps, cA, mB, a.pad_margin)
                elif meth == "ours":
                    pa, pb = ours_pairs(nets[S], A, B, a.max_kp, a.desc, mA, mB, a.ratio)
                else:
                    pa, pb = classical(meth, A, B, a.ratio, mA, mB)
                r = score(pa, pb, p.H_ab, A.shape[1], A.shape[0], a.estimator, a.ransac_iters)
                r.update({"set": s, "pair": p.name, "method": meth})
                rows.append(r)
        print(f"{s}: {len(lst)} pairs done ({time.time() - t0:.0f}s)", flush=True)
    summ = summarize(rows)
    print(json.dumps(summ, indent=1))
    if a.out:
        json.dump({"args": vars(a), "summary": summ, "rows": rows}, open(a.out, "w"), indent=1)


if __name__ == "__main__":
    main()

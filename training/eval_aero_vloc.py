#!/usr/bin/env python3
"""The aero-vloc-sample UAV query against its satellite tile: ours vs OpenCV ORB / SIFT.

  python training/eval_aero_vloc.py --ckpt training/checkpoints/ship_v8/weights.pt [--out R.json]

The ground truth here is weaker than the pairs' of eval_pairs.py: only the query's centre
(lat/lon, good to about 10 m per the data README) is known, the query is already north-up, and
its ground sample distance is a visual estimate (about 5 cm/px). So there is no pixel-exact
transform, and "correct within 3 px" cannot be measured. Instead, with the same inputs for
every method:

  - the query is resized to the tile's GSD (0.338 m/px) from an assumed query GSD, and
    centred on a black square canvas the size of the search window. The README's visual
    estimate is 5 cm/px; street spacing and roof sizes suggest nearer 7-8 cm/px, so each
    method is run at every GSD of --query-gsd (the same list for all: a user's scale prior is
    rough);
  - the search window is a fixed 1000 x 1000 px crop of tile 0 (338 m square) that contains the
    query's footprint; its position does not depend on the GT centre beyond containing it;
  - matches: mutual nearest neighbours (ours) or brute-force cross-check (ORB / SIFT, 2000
    features); RANSAC homography (5 px);
  - centre error: the query centre mapped by the fitted homography vs the GT centre, metres;
  - near-GT matches: matches within 30 px (10 m, the GT's own uncertainty) of the approximate
    GT transform (north-up, the estimated scale, the GT centre);
  - success: centre error <= 20 m (twice the GT uncertainty) with >= 8 RANSAC inliers.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import cv2
import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from eval_pairs import classical, mutual_nn  # noqa: E402
from skyloc_train.features import extract, load_net  # noqa: E402

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))
cv2.setNumThreads(1)

TILE_GSD_M = 0.338
GT_TILE_PX = (421.0, 582.9)
WINDOW = (0, 100, 1000)  # x0, y0, side (tile 0 pixels)
NEAR_GT_PX = 30.0
SUCCESS_M = 20.0
MIN_INLIERS = 8


def inputs(data: str, query_gsd_m: float):
    q = cv2.cvtColor(cv2.imread(os.path.join(data, "aero-vloc-sample/queries/0.jpg")), cv2.COLOR_BGR2RGB)
    t = cv2.cvtColor(cv2.imread(os.path.join(data, "aero-vloc-sample/map/0.png")), cv2.COLOR_BGR2RGB)
    x0, y0, side = WINDOW
    window = np.ascontiguousarray(t[y0:y0 + side, x0:x0 + side])
    f = query_gsd_m / TILE_GSD_M
    qs = cv2.resize(q, (round(q.shape[1] * f), round(q.shape[0] * f)), interpolation=cv2.INTER_AREA)
    canvas = np.zeros((side, side, 3), np.uint8)
    ox, oy = (side - qs.shape[1]) // 2, (side - qs.shape[0]) // 2
    canvas[oy:oy + qs.shape[0], ox:ox + qs.shape[1]] = qs
    centre = np.array([ox + (qs.shape[1] - 1) / 2, oy + (qs.shape[0] - 1) / 2])
    # Approximate GT: the canvas maps to the window by a translation (north-up, same GSD).
    shift = np.array([GT_TILE_PX[0] - x0, GT_TILE_PX[1] - y0]) - centre
    return canvas, window, centre, shift


def score(pa, pb, centre, shift):
    out = {"matches": int(len(pa)), "near_gt": 0, "inliers": 0, "centre_error_m": None, "success": False}
    if len(pa):
        out["near_gt"] = int((np.linalg.norm(pa + shift - pb, axis=1) <= NEAR_GT_PX).sum())
    if len(pa) >= 4:
        H, inl = cv2.findHomography(pa.astype(np.float32), pb.astype(np.float32), cv2.RANSAC, 5.0)
        if H is not None:
            c = H @ np.array([centre[0], centre[1], 1.0])
            got = c[:2] / c[2]
            err = float(np.linalg.norm(got - (centre + shift)) * TILE_GSD_M)
            out.update(inliers=int(inl.sum()), centre_error_m=err)
            out["success"] = bool(err <= SUCCESS_M and out["inliers"] >= MIN_INLIERS)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default=None, help="our checkpoint (omit: baselines only)")
    ap.add_argument("--size", type=int, default=672, help="our network input side (a multiple of 224)")
    ap.add_argument("--max-kp", type=int, default=2000)
    ap.add_argument("--data", default=os.environ.get("SKYLOC_DATA", os.path.join(os.path.dirname(
        os.path.abspath(__file__)), "..", "..", "shared", "data")))
    ap.add_argument("--query-gsd", default="0.05,0.0625,0.075", help="assumed query GSDs, m/px")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    net = load_net(a.ckpt, a.size) if a.ckpt else None
    rows = []
    for gsd in [float(g) for g in a.query_gsd.split(",")]:
        canvas, window, centre, shift = inputs(a.data, gsd)
        if net is not None:
            with torch.no_grad():
                ka, da, _ = extract(net, canvas, a.max_kp)
                kb, db, _ = extract(net, window, a.max_kp)
            i, j = mutual_nn(da, db)
            rows.append({"method": "ours", "query_gsd_m": gsd, **score(ka[i], kb[j], centre, shift)})
        for m in ("orb", "sift"):
            pa, pb = classical(m, canvas, window)
            rows.append({"method": m, "query_gsd_m": gsd, **score(pa, pb, centre, shift)})
    res = {"args": vars(a), "window": WINDOW, "rows": rows}
    print(json.dumps(res, indent=1))
    if a.out:
        json.dump(res, open(a.out, "w"), indent=1)


if __name__ == "__main__":
    main()

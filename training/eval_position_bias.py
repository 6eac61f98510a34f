#!/usr/bin/env python3
"""Does a model match by position in the crop? A check for the shortcut ship_v1 learned.

  python training/eval_position_bias.py --model ship_v8=training/checkpoints/ship_v8/weights.pt \
      [--model NAME=CKPT ...] [--n 20] [--out training/results/position_bias.json]

Two 224 x 224 crops of one held-out image (the second image of the first N srif validation
pairs, held out by file like every evaluation here), the second crop offset by (dx, dy) from
the first. The same image on both sides, so there is no domain gap: a good matcher gets most
matches right. A right match satisfies pA = pB + (dx, dy) (within 3 px); an *identity* match
has pA = pB (within 3 px), i.e. it pairs the same crop position, which the content does not
support once the offset exceeds the 3 px tolerance. A matcher that sees only content puts an
identity match at chance, about pi * 3^2 / 224^2 = 0.056 % of its matches; a network that learned
where in the crop a point is (padding and window borders reveal it) puts more there.
ORB and SIFT are the position-free controls; ship_v1 (trained with only +-16 px relative shift
between its crops, recoverable from git history: `git show 194a625:training/checkpoints/ship_v1/last.pt`)
is the positive control.

Why it matters: on the cross-season Akagi pairs our models get 2-5 correct matches per pair
among ~250; a bias worth ~1 % of the matches is then as large as the signal, and it pulls
RANSAC towards the identity.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import eval_pairs as E  # noqa: E402
from skyloc_train import data as D  # noqa: E402
from skyloc_train.features import load_net  # noqa: E402

CROP = 224
ORIGIN = 100
CORRECT_PX = 3.0
OFFSETS = [(64, 48), (48, 0), (0, 56), (-40, 56), (96, 96)]

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))


def crops(img, dx, dy):
    a = img[ORIGIN:ORIGIN + CROP, ORIGIN:ORIGIN + CROP]
    b = img[ORIGIN + dy:ORIGIN + dy + CROP, ORIGIN + dx:ORIGIN + dx + CROP]
    return np.ascontiguousarray(a), np.ascontiguousarray(b)


def counts(pa, pb, dx, dy):
    """(matches, right, identity) for matched points pa (crop A pixels) and pb (crop B pixels)."""
    if not len(pa):
        return 0, 0, 0
    right = int((np.linalg.norm(pa - (pb + [dx, dy]), axis=1) <= CORRECT_PX).sum())
    ident = int((np.linalg.norm(pa - pb, axis=1) <= CORRECT_PX).sum())
    return len(pa), right, ident


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", action="append", default=[], metavar="NAME=CKPT")
    ap.add_argument("--n", type=int, default=20, help="held-out srif images used")
    ap.add_argument("--data", default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    sources = D.load_sources(D.data_root(a.data))
    keep = set(D.make_split(sources)["val"]["srif-optical-optical"])
    pairs = sorted((p for p in sources["srif-optical-optical"] if p.name in keep), key=lambda p: int(p.name))[: a.n]
    nets = {}
    for spec in a.model:
        name, path = spec.split("=", 1)
        nets[name] = load_net(path, CROP)
    cache = D.ImageCache()
    tot = {m: [0, 0, 0] for m in list(nets) + ["orb", "sift"]}
    for p in pairs:
        img = cache.rgb(p.b)
        for dx, dy in OFFSETS:
            A, B = crops(img, dx, dy)
            found = {m: E.classical(m, A, B) for m in ("orb", "sift")}
            for name, net in nets.items():
                found[name] = E.ours_pairs(net, A, B, 2000)
            for m, (pa, pb) in found.items():
                tot[m] = [x + y for x, y in zip(tot[m], counts(pa, pb, dx, dy))]
    chance = np.pi * CORRECT_PX ** 2 / CROP ** 2
    summary = {}
    for m, (n, right, ident) in tot.items():
        summary[m] = {"matches": n, "right_frac": right / max(n, 1), "identity_frac": ident / max(n, 1),
                      "identity_over_chance": ident / max(n, 1) / chance}
        print(f"{m:>10}: {n:6d} matches, right {right / max(n, 1):.3f}, identity {ident / max(n, 1):.4f} "
              f"({summary[m]['identity_over_chance']:.1f}x chance)")
    if a.out:
        json.dump({"args": vars(a), "offsets": OFFSETS, "crop": CROP, "chance_identity_frac": chance,
                   "images": [p.name for p in pairs], "summary": summary}, open(a.out, "w"), indent=1)


if __name__ == "__main__":
    main()

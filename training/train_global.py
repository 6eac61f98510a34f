#!/usr/bin/env python3
"""Train the NetVLAD global descriptor (spec §4) on top of a trained, FROZEN Swin-Descriptors
backbone (one network pass gives local + global features).

  python training/train_global.py --local-ckpt training/runs/ship_v1/best.pt --name glob_v1 --steps 400

Features: a decoder level of the Swin U-Net (--level 1 -> 28x28 x 2C for the shipped config).
Head: per-location L2, soft-assignment 1x1 conv (K clusters), residuals, intra-norm, L2, then a
PCA-whitening linear projection (initialised from the PCA of training VLAD vectors, then learned)
to --dim (<= 512) and L2.

Training pairs = two views of the same ground (different date / sensor where the source has it,
always different rotation / scale / photometry, centre offset <= --pos-jitter px); negatives =
the other places in the batch (symmetric InfoNCE, temperature --tau).  Places come from the
TRAIN split only; recall@1/5 is measured on the held-out validation files (query view from
image B, database of all validation places' views from image A).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time

import cv2
import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from skyloc_train import data as D  # noqa: E402
from skyloc_train.features import load_net  # noqa: E402
from skyloc_train.swin_unet import NetVLAD  # noqa: E402

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))
HERE = os.path.dirname(os.path.abspath(__file__))

GLOBAL_SOURCES = ["akagi-uav-satellite", "srif-optical-optical", "skoltech-uav-satellite-kpts",
                  "fotbcd-ign-orthophoto", "levir-cd-samples", "dsifn-cd-samples", "xbd-joplin-samples",
                  "whu-cd-samples", "cdd-season-varying-sample", "ortholoc-dop-xdop", "synthetic"]


class ViewSampler:
    """Two views of the same place: crop of A around cA and crop of B around H_ab(cA)."""

    def __init__(self, sources, crop=224):
        self.items = [p for s in GLOBAL_SOURCES for p in sources.get(s, [])]
        self.cache = D.ImageCache()
        self.crop = crop

    def view(self, img, mask, c, rng, rot=True, scale=(0.7, 1.4), jitter=0.0, photo=True):
        c0 = (self.crop - 1) / 2.0
        th = rng.uniform(0, 2 * math.pi) if rot else 0.0
        h, w = img.shape[:2]
        smax = max(0.6, min(h, w) / self.crop)
        s = math.exp(rng.uniform(math.log(min(scale[0], smax)), math.log(min(scale[1], smax))))
        j = rng.uniform(-jitter, jitter, 2)
        H = D._T(c[0] + j[0], c[1] + j[1]) @ D._RS(th, s) @ D._T(-c0, -c0)
        out = cv2.warpPerspective(img, H, (self.crop, self.crop), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        if photo:
            out = D.photometric(out, rng, strong=False)
        return out

    def place(self, p, rng):
        A, B = self.cache.rgb(p.a), self.cache.rgb(p.b)
        mA, mB = self.cache.valid(p, "a"), self.cache.valid(p, "b")
        ys, xs = np.nonzero(mA[::8, ::8])
        for _ in range(20):
            k = rng.integers(len(ys))
            cA = np.array([xs[k] * 8.0, ys[k] * 8.0])
            cB = D._apply(p.H_ab, cA[None])[0]
            if 0 <= cB[0] < B.shape[1] and 0 <= cB[1] < B.shape[0] and mB[int(cB[1]), int(cB[0])]:
                return A, B, cA, cB
        return None


def vlad_feats(net, x, level):
    with torch.no_grad():
        z, skips = net.encode(x)
        _, mids = net.decode(z, skips, return_mid=True)
        t = mids[level]
        B, L, C = t.shape
        r = int(round(math.sqrt(L)))
        return t.transpose(1, 2).reshape(B, C, r, r)


def batch_views(vs, items, rng, n, jitter):
    a, b = [], []
    chosen = rng.choice(len(items), size=n, replace=len(items) < n)
    for k in chosen:
        p = items[k]
        r = vs.place(p, rng)
        if r is None:
            continue
        A, B, cA, cB = r
        a.append(D.normalize(vs.view(A, None, cA, rng)))
        b.append(D.normalize(vs.view(B, None, cB, rng, jitter=jitter)))
    return torch.from_numpy(np.stack(a)), torch.from_numpy(np.stack(b))


@torch.no_grad()
def recall(net, head, level, val_items, vs, seed=7, per_item=2):
    """Database: view of A at per_item places per validation pair (no rotation);
    queries: rotated / rescaled views of B at the same places.  Positive = same place."""
    rng = np.random.default_rng(seed)
    db, q = [], []
    for p in val_items:
        for _ in range(per_item):
            r = vs.place(p, rng)
            if r is None:
                continue
            A, B, cA, cB = r
            db.append(D.normalize(vs.view(A, None, cA, rng, rot=False, scale=(1.0, 1.0), photo=False)))
            q.append(D.normalize(vs.view(B, None, cB, rng)))
    gd, gq = [], []
    for i in range(0, len(db), 8):
        gd.append(head(vlad_feats(net, torch.from_numpy(np.stack(db[i:i + 8])), level)))
        gq.append(head(vlad_feats(net, torch.from_numpy(np.stack(q[i:i + 8])), level)))
    gd, gq = torch.cat(gd), torch.cat(gq)
    sim = gq @ gd.t()
    rank = (sim >= sim.diag()[:, None]).sum(1) - 1  # ties count against the query
    return {"n": len(db), "r1": float((rank < 1).float().mean()), "r5": float((rank < 5).float().mean())}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--local-ckpt", required=True)
    ap.add_argument("--name", required=True)
    ap.add_argument("--level", type=int, default=3, help="decoder level (3 = last, best measured)")
    ap.add_argument("--K", type=int, default=32)
    ap.add_argument("--dim", type=int, default=256)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--batch", type=int, default=12)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--tau", type=float, default=0.05)
    ap.add_argument("--pos-jitter", type=float, default=16.0)
    ap.add_argument("--pca-batches", type=int, default=12, help="x 2 x 16 views for the PCA init")
    ap.add_argument("--whiten-shrink", type=float, default=0.1)
    ap.add_argument("--val-every", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--data", default=None)
    a = ap.parse_args()
    run = os.path.join(HERE, "runs", a.name)
    os.makedirs(run, exist_ok=True)
    torch.manual_seed(a.seed)
    net = load_net(a.local_ckpt)
    for q in net.parameters():
        q.requires_grad_(False)
    sources = D.load_sources(D.data_root(a.data))
    split = D.make_split(sources)
    tr = D.apply_split(sources, split, "train")
    va = D.apply_split(sources, split, "val")
    vs = ViewSampler(tr)
    vs_val = ViewSampler(va)
    rng = np.random.default_rng([a.seed, 10 ** 6])
    # init: centroids from sampled features, WPCA from PCA-whitening of VLAD vectors
    xa, xb = batch_views(vs, vs.items, rng, 24, a.pos_jitter)
    f = torch.cat([vlad_feats(net, xa, a.level), vlad_feats(net, xb, a.level)])
    C = f.shape[1]
    head = NetVLAD(C, a.K, a.dim)
    head.init_from_features(F.normalize(f, dim=1).permute(0, 2, 3, 1).reshape(-1, C))
    with torch.no_grad():
        vl = []
        for _ in range(a.pca_batches):
            xa, xb = batch_views(vs, vs.items, rng, 16, a.pos_jitter)
            vl.append(head.vlad(vlad_feats(net, xa, a.level)))
            vl.append(head.vlad(vlad_feats(net, xb, a.level)))
        V = torch.cat(vl).double()
        mu = V.mean(0)
        U, S, Vt = torch.linalg.svd(V - mu, full_matrices=False)
        k = min(a.dim, Vt.shape[0])
        W = torch.zeros(a.dim, V.shape[1], dtype=torch.float64)
        Sn = S[:k] / math.sqrt(V.shape[0])
        # PCA whitening with shrinkage (keeps the projection well conditioned)
        W[:k] = Vt[:k] / torch.sqrt(Sn[:, None] ** 2 + (a.whiten_shrink * Sn[0]) ** 2)
        head.wpca.weight.copy_(W.float())
        head.wpca.bias.copy_(-(W @ mu).float())
    opt = torch.optim.Adam(head.parameters(), a.lr)
    log = open(os.path.join(run, "log.csv"), "w", newline="")
    wr = csv.writer(log); wr.writerow(["step", "loss", "val_r1", "val_r5", "val_n"])
    r = recall(net, head, a.level, vs_val.items, vs_val)
    print("init", r, flush=True)
    wr.writerow([0, "", r["r1"], r["r5"], r["n"]]); log.flush()
    best = -1
    t0 = time.time()
    for step in range(1, a.steps + 1):
        rng = np.random.default_rng([a.seed, step])
        xa, xb = batch_views(vs, vs.items, rng, a.batch, a.pos_jitter)
        ga = head(vlad_feats(net, xa, a.level))
        gb = head(vlad_feats(net, xb, a.level))
        lg = ga @ gb.t() / a.tau
        tgt = torch.arange(len(ga))
        loss = 0.5 * (F.cross_entropy(lg, tgt) + F.cross_entropy(lg.t(), tgt))
        opt.zero_grad(); loss.backward(); opt.step()
        row = [step, f"{loss.item():.4f}", "", "", ""]
        if step % a.val_every == 0 or step == a.steps:
            r = recall(net, head, a.level, vs_val.items, vs_val)
            row[2:] = [r["r1"], r["r5"], r["n"]]
            print(f"step {step} loss {loss.item():.4f} val {r} ({time.time() - t0:.0f}s)", flush=True)
            if r["r1"] + r["r5"] > best:
                best = r["r1"] + r["r5"]
                torch.save({"head": head.state_dict(), "level": a.level, "K": a.K, "dim": a.dim, "C": C,
                            "local_ckpt": a.local_ckpt, "step": step, "val": r}, os.path.join(run, "best.pt"))
        wr.writerow(row); log.flush()
    torch.save({"head": head.state_dict(), "level": a.level, "K": a.K, "dim": a.dim, "C": C,
                "local_ckpt": a.local_ckpt, "step": a.steps}, os.path.join(run, "last.pt"))
    print("done", flush=True)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Train the NetVLAD global descriptor (spec §4) on top of a trained, FROZEN Swin-Descriptors
backbone (one network pass gives local + global features), or -- for the comparison issue #3 asks
for -- on a separate small CNN trained with the head (`--backbone cnn`, skyloc_train/cnn_global.py).

  python training/train_global.py --local-ckpt training/runs/ship_v1/best.pt --name glob_v1 --steps 400
  python training/train_global.py --backbone cnn --name globcnn_v1 --steps 2000 --lr 3e-4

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
from skyloc_train.cnn_global import SmallVGG  # noqa: E402
from skyloc_train.swin_unet import NetVLAD  # noqa: E402

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))
HERE = os.path.dirname(os.path.abspath(__file__))

GLOBAL_SOURCES = ["akagi-uav-satellite", "srif-optical-optical", "skoltech-uav-satellite-kpts",
                  "fotbcd-ign-orthophoto", "levir-cd-samples", "dsifn-cd-samples", "xbd-joplin-samples",
                  "whu-cd-samples", "cdd-season-varying-sample", "ortholoc-dop-xdop", "synthetic"]


class ViewSampler:
    """Two views of the same place: crop of A around cA and crop of B around H_ab(cA)."""

    def __init__(self, sources, crop=224, names=GLOBAL_SOURCES):
        self.items = [p for s in names for p in sources.get(s, [])]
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


class SwinFeatures(torch.nn.Module):
    """The frozen Swin-Descriptors decoder level `level` as a (B, C, r, r) feature map."""

    trainable = False

    def __init__(self, ckpt, level):
        super().__init__()
        self.net, self.level = load_net(ckpt), level
        for q in self.net.parameters():
            q.requires_grad_(False)

    def forward(self, x):
        return vlad_feats(self.net, x, self.level)


class CNNFeatures(torch.nn.Module):
    """The separate small CNN (skyloc_train.cnn_global.SmallVGG), trained with the head."""

    trainable = True

    def __init__(self):
        super().__init__()
        self.net = SmallVGG()

    def forward(self, x):
        return self.net(x)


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


def validation_views(val_items, vs, seed=7, per_item=2):
    """The held-out retrieval benchmark, as uint8 RGB views: database = view of A at per_item
    places per validation pair (no rotation, no photometric change); queries = rotated /
    rescaled / photometric views of B at the same places (query i's positive is database i)."""
    rng = np.random.default_rng(seed)
    db, q = [], []
    for p in val_items:
        for _ in range(per_item):
            r = vs.place(p, rng)
            if r is None:
                continue
            A, B, cA, cB = r
            db.append(vs.view(A, None, cA, rng, rot=False, scale=(1.0, 1.0), photo=False))
            q.append(vs.view(B, None, cB, rng))
    return db, q


def recall_from(gq, gd):
    """Recall@1/5 of L2-normalized query / database descriptors (rows), positive = same index."""
    sim = gq @ gd.t()
    rank = (sim >= sim.diag()[:, None]).sum(1) - 1  # ties count against the query
    return {"n": len(gd), "r1": float((rank < 1).float().mean()), "r5": float((rank < 5).float().mean())}


@torch.no_grad()
def embed(fn, views, batch=8):
    """fn (normalized NCHW batch -> descriptors) over uint8 RGB views, `batch` at a time."""
    out = []
    for i in range(0, len(views), batch):
        out.append(fn(torch.from_numpy(np.stack([D.normalize(v) for v in views[i:i + batch]]))))
    return torch.cat(out)


@torch.no_grad()
def recall(feats, head, val_items, vs, seed=7, per_item=2):
    """Recall@1/5 of feats + head on `validation_views`."""
    was_training = feats.training
    feats.eval()
    db, q = validation_views(val_items, vs, seed, per_item)
    fn = lambda x: head(feats(x))  # noqa: E731
    r = recall_from(embed(fn, q), embed(fn, db))
    feats.train(was_training)
    return r


def plot(run, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = list(csv.DictReader(open(os.path.join(run, "log.csv"))))
    st = [int(r["step"]) for r in rows if r["loss"]]
    lo = [float(r["loss"]) for r in rows if r["loss"]]
    vs = [r for r in rows if r["val_r1"]]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    if lo:
        k = max(1, len(lo) // 50)
        sm = np.convolve(lo, np.ones(k) / k, mode="valid")
        ax[0].plot(st[k - 1:], sm, label=f"InfoNCE (running mean of {k})")
    ax[0].set_xlabel("step"); ax[0].legend()
    for key, lab in (("val_r1", "recall@1"), ("val_r5", "recall@5")):
        ax[1].plot([int(r["step"]) for r in vs], [float(r[key]) for r in vs], "o-", label=lab)
    ax[1].set_xlabel("step"); ax[1].set_title("held-out places"); ax[1].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(os.path.join(run, "curves.png"), dpi=90)
    plt.close(fig)


def save(path, a, feats, head, C, step, val=None, opt=None):
    ck = {"head": head.state_dict(), "K": a.K, "dim": a.dim, "C": C, "step": step, "val": val,
          "backbone": a.backbone}
    if a.backbone == "swin":
        ck.update(level=a.level, local_ckpt=a.local_ckpt)
    else:
        ck["cnn"] = feats.net.state_dict()
    if opt is not None:
        ck["opt"] = opt.state_dict()
    torch.save(ck, path)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--backbone", default="swin", choices=["swin", "cnn"],
                    help="swin: frozen Swin-Descriptors decoder level (one pass for local + global); "
                         "cnn: a separate small VGG-style CNN trained with the head")
    ap.add_argument("--local-ckpt", default=None, help="Swin-Descriptors checkpoint (--backbone swin)")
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
    ap.add_argument("--max-minutes", type=float, default=0, help="stop (with checkpoint) after this wall time")
    ap.add_argument("--resume", action="store_true", help="continue from runs/<name>/last.pt")
    ap.add_argument("--region-refs", default="", help="comma list of data folders whose reference/*.png join "
                                                        "training (as in train_local.py)")
    ap.add_argument("--region-prob", type=float, default=0.5, help="probability that a batch holds one region view pair")
    ap.add_argument("--init", default="", help="start from this --backbone cnn checkpoint (fresh optimizer)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--data", default=None)
    a = ap.parse_args()
    if a.backbone == "swin" and not a.local_ckpt:
        ap.error("--backbone swin needs --local-ckpt")
    if a.init and a.backbone != "cnn":
        ap.error("--init is for --backbone cnn")
    run = os.path.join(HERE, "runs", a.name)
    os.makedirs(run, exist_ok=True)
    json.dump(vars(a), open(os.path.join(run, "args.json"), "w"), indent=1)
    torch.manual_seed(a.seed)
    feats = SwinFeatures(a.local_ckpt, a.level) if a.backbone == "swin" else CNNFeatures()
    sources = D.load_sources(D.data_root(a.data), [r for r in a.region_refs.split(",") if r])
    split = D.make_split(sources)
    tr = D.apply_split(sources, split, "train")
    va = D.apply_split(sources, split, "val")
    vs = ViewSampler(tr)
    # The deployment region's reference imagery (never its photos), at most one view pair per
    # batch: its views overlap, so two in one batch would be each other's false negatives.
    region = ViewSampler(tr, names=["region-reference"]) if a.region_refs else None
    vs_val = ViewSampler(va)
    rng = np.random.default_rng([a.seed, 10 ** 6])
    # init: centroids from sampled features, WPCA from PCA-whitening of VLAD vectors
    feats.eval()
    with torch.no_grad():
        xa, xb = batch_views(vs, vs.items, rng, 24, a.pos_jitter)
        f = torch.cat([feats(xa), feats(xb)])
    C = f.shape[1]
    head = NetVLAD(C, a.K, a.dim)
    head.init_from_features(F.normalize(f, dim=1).permute(0, 2, 3, 1).reshape(-1, C))
    with torch.no_grad():
        vl = []
        for _ in range(a.pca_batches):
            xa, xb = batch_views(vs, vs.items, rng, 16, a.pos_jitter)
            vl.append(head.vlad(feats(xa)))
            vl.append(head.vlad(feats(xb)))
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
    if a.init:
        ck = torch.load(a.init, map_location="cpu", weights_only=False)
        feats.net.load_state_dict(ck["cnn"])
        head.load_state_dict(ck["head"])
        print("initialized from", a.init, "step", ck.get("step"), flush=True)
    params = list(head.parameters()) + (list(feats.parameters()) if feats.trainable else [])
    opt = torch.optim.Adam(params, a.lr)
    first = 1
    last_path = os.path.join(run, "last.pt")
    if a.resume and os.path.exists(last_path):
        ck = torch.load(last_path, map_location="cpu", weights_only=False)
        head.load_state_dict(ck["head"])
        if feats.trainable:
            feats.net.load_state_dict(ck["cnn"])
        opt.load_state_dict(ck["opt"])
        first = ck["step"] + 1
        log = open(os.path.join(run, "log.csv"), "a", newline="")
        wr = csv.writer(log)
        print("resumed at step", first, flush=True)
    else:
        log = open(os.path.join(run, "log.csv"), "w", newline="")
        wr = csv.writer(log); wr.writerow(["step", "loss", "val_r1", "val_r5", "val_n", "wall_s"])
        r = recall(feats, head, vs_val.items, vs_val)
        print("init", r, flush=True)
        wr.writerow([0, "", r["r1"], r["r5"], r["n"], 0]); log.flush()
    best = -1
    t0 = time.time()
    feats.train(feats.trainable)
    for step in range(first, a.steps + 1):
        rng = np.random.default_rng([a.seed, step])
        if region is not None and region.items and rng.random() < a.region_prob:
            xa, xb = batch_views(vs, vs.items, rng, a.batch - 1, a.pos_jitter)
            ra, rb = batch_views(region, region.items, rng, 1, a.pos_jitter)
            xa, xb = torch.cat([xa, ra]), torch.cat([xb, rb])
        else:
            xa, xb = batch_views(vs, vs.items, rng, a.batch, a.pos_jitter)
        ga = head(feats(xa))
        gb = head(feats(xb))
        lg = ga @ gb.t() / a.tau
        tgt = torch.arange(len(ga))
        loss = 0.5 * (F.cross_entropy(lg, tgt) + F.cross_entropy(lg.t(), tgt))
        opt.zero_grad(); loss.backward(); opt.step()
        row = [step, f"{loss.item():.4f}", "", "", "", round(time.time() - t0, 1)]
        out_of_time = a.max_minutes and time.time() - t0 > 60 * a.max_minutes
        if step % a.val_every == 0 or step == a.steps or out_of_time:
            r = recall(feats, head, vs_val.items, vs_val)
            row[2:5] = [r["r1"], r["r5"], r["n"]]
            print(f"step {step} loss {loss.item():.4f} val {r} ({time.time() - t0:.0f}s)", flush=True)
            if r["r1"] + r["r5"] > best:
                best = r["r1"] + r["r5"]
                save(os.path.join(run, "best.pt"), a, feats, head, C, step, r)
            save(last_path, a, feats, head, C, step, r, opt)
        wr.writerow(row); log.flush()
        if out_of_time:
            print(f"stopped after {a.max_minutes} min at step {step} (resume with --resume)", flush=True)
            break
    else:
        save(last_path, a, feats, head, C, a.steps, None, opt)
    log.close()
    plot(run, f"{a.name} ({a.backbone} backbone)")
    print("done", flush=True)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Train Swin-Descriptors (local features) with the CurriculumLoc loss (spec §3.4).

  python training/train_local.py --name ship_v1 --steps 6000
  python training/train_local.py --name ship_v1 --resume          # continue from runs/ship_v1/last.pt

Writes training/runs/<name>/{args.json, split.json, log.csv, curves.png, last.pt, best.pt, log.txt}.
Deterministic given --seed: sample k is drawn from numpy Generator(seed, k), torch RNG state is
checkpointed, CPU kernels run in deterministic mode.  Threads: SKYLOC_TRAIN_THREADS (default 1).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time

import numpy as np

os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # deterministic cuBLAS when on CUDA
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from skyloc_train.swin_unet import CONFIGS, SwinUNet, SwinUNetConfig, count_params  # noqa: E402
from skyloc_train.loss import pair_loss, dense_info_nce, variance_cov_reg  # noqa: E402
from skyloc_train import data as D  # noqa: E402

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))
HERE = os.path.dirname(os.path.abspath(__file__))


def lr_at(step, a):
    """Paper schedule scaled to the budget: Adam 1e-3, halved every `halve_every` steps
    (paper: every 10 of 50 epochs -> steps/5), plus a short linear warm-up (ours)."""
    lr = a.lr * (0.5 ** (step // a.halve_every))
    if a.warmup > 0 and step < a.warmup:
        lr *= (step + 1) / a.warmup
    return lr


def aux_w(step, a):
    """Curriculum: InfoNCE weight decays linearly from aux_nce to 0 over aux_until * steps;
    afterwards training is the pure spec §3.4 loss."""
    end = a.aux_until * a.steps
    return 0.0 if end <= 0 or step >= end else a.aux_nce * (1.0 - step / end)


def difficulty(step, a):
    """Geometric curriculum (ours): augmentation ranges grow linearly to full (360° rotation,
    scale 0.5-2, tilt) over the first curriculum_frac of the steps."""
    end = a.curriculum_frac * a.steps
    return 1.0 if end <= 0 else min(1.0, step / end)


def build_val(a, sources, split):
    """Fixed validation crops: stratified over the held-out files (seed 42)."""
    val_src = D.apply_split(sources, split, "val")
    groups = [("akagi-uav-satellite", a.val_n // 3), ("srif-optical-optical", a.val_n // 3)]
    rest = {k: v for k, v in val_src.items() if k not in dict(groups) and v}
    out = []
    for name, n in groups:
        if val_src.get(name):
            sp = D.PairSampler({name: val_src[name]}, shift_px=a.shift_px)
            out += [(name, s) for s in D.fixed_val_set(sp, n, seed=42)]
    if rest:
        sp = D.PairSampler(rest, shift_px=a.shift_px)
        out += [("other", s) for s in D.fixed_val_set(sp, a.val_n - len(out), seed=43)]
    return out


@torch.no_grad()
def validate(model, val):
    model.eval()
    dev = next(model.parameters()).device
    agg = {}
    for g, s in val:
        x1, x2, i1, i2 = D.to_torch(s, dev)
        f = model(torch.cat([x1, x2]), train_stride8=True)
        loss, st = pair_loss(f[:1], f[1:], i1, i2, return_stats=True)
        st["loss"] = loss.item()
        for key in (g, "all"):
            agg.setdefault(key, []).append(st)
    model.train()
    res = {}
    for key, lst in agg.items():
        for m in ("loss", "acc1", "acc0", "mutual_exact"):
            res[f"{key}/{m}"] = float(np.mean([x[m] for x in lst]))
    return res


def plot(run_dir):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = list(csv.DictReader(open(os.path.join(run_dir, "log.csv"))))
    if not rows:
        return
    st = [int(r["step"]) for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    ax[0].plot(st, [float(r["train_loss"]) for r in rows], label="train loss (running mean)")
    vs = [(int(r["step"]), r) for r in rows if r.get("val_all_loss")]
    if vs:
        ax[0].plot([s for s, _ in vs], [float(r["val_all_loss"]) for _, r in vs], "o-", label="val loss")
        for k, lab in (("val_all_acc1", "val NN within 1 cell (all)"),
                       ("val_akagi_acc1", "val NN within 1 cell (akagi)"),
                       ("val_srif_acc1", "val NN within 1 cell (srif)"),
                       ("val_all_mutual", "val mutual-NN exact (all)")):
            ax[1].plot([s for s, _ in vs], [float(r[k]) for _, r in vs], "o-", label=lab)
    ax[0].set_xlabel("step"); ax[0].legend(); ax[0].grid(alpha=.3)
    ax[1].set_xlabel("step"); ax[1].legend(); ax[1].grid(alpha=.3); ax[1].set_ylim(0, 1)
    fig.tight_layout()
    fig.savefig(os.path.join(run_dir, "curves.png"), dpi=90)
    plt.close(fig)


FIELDS = ["step", "wall_s", "lr", "aux_w", "difficulty", "train_loss", "train_acc1", "train_nce", "train_var", "val_all_loss", "val_all_acc1",
          "val_all_acc0", "val_all_mutual", "val_akagi_loss", "val_akagi_acc1", "val_srif_loss",
          "val_srif_acc1", "val_other_loss", "val_other_acc1"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--name", required=True)
    ap.add_argument("--config", default="shipped", choices=sorted(CONFIGS))
    ap.add_argument("--cfg-json", default=None, help="JSON dict overriding config fields")
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--halve-every", type=int, default=0, help="default steps/5 (paper: 10 of 50 epochs)")
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--val-every", type=int, default=250)
    ap.add_argument("--ckpt-every", type=int, default=250)
    ap.add_argument("--val-n", type=int, default=48)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--data", default=None, help="data root (default $SKYLOC_DATA or /work/shared/data)")
    ap.add_argument("--max-minutes", type=float, default=0, help="stop (with checkpoint) after this wall time")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--aux-nce", type=float, default=1.0, help="initial weight of the InfoNCE warm-up term")
    ap.add_argument("--aux-until", type=float, default=0.4, help="fraction of steps over which it decays to 0")
    ap.add_argument("--only-sources", default="", help="comma list: restrict training sources (debug)")
    ap.add_argument("--photo-min", type=float, default=0.3, help="photometric strength at difficulty 0")
    ap.add_argument("--curriculum-frac", type=float, default=0.5)
    ap.add_argument("--var-w", type=float, default=1.0, help="anti-collapse variance hinge weight (0 = off)")
    ap.add_argument("--cov-w", type=float, default=0.04, help="anti-collapse covariance weight")
    ap.add_argument("--device", default="auto", help="auto (cuda if available) | cpu | cuda")
    ap.add_argument("--shift-px", type=float, default=16.0,
                    help="relative crop shift range in px (16 = ship_v1; larger defeats the position shortcut)")
    ap.add_argument("--min-shift-px", type=float, default=0.0,
                    help="smallest relative shift (px, max of |x|, |y|) of the training pairs; > 32 px = the "
                         "safe radius makes the same crop position a negative in every pair (validation unchanged)")
    ap.add_argument("--region-refs", default="", help="comma list of data folders whose reference/*.png join training as source region-reference")
    ap.add_argument("--region-weight", type=float, default=0.3, help="sampling weight of region-reference")
    ap.add_argument("--source-weight", action="append", default=[], metavar="SOURCE=W",
                    help="override one source's sampling weight (repeatable; data.SOURCE_WEIGHTS)")
    ap.add_argument("--init", default="", help="start from this checkpoint's weights (fresh optimizer, step 0)")
    ap.add_argument("--rot-uniform-prob", type=float, default=None,
                    help="probability of a uniform 0-360 deg relative rotation at every difficulty (default: 0.5 x difficulty)")
    ap.add_argument("--lowres-prob", type=float, default=0.0,
                    help="probability that one crop of a training pair is seen 1.5x to --lowres-max coarser and "
                         "upsampled back (the runtime's upsampled orthophoto tile vs a sharp photo); 0 = off")
    ap.add_argument("--lowres-max", type=float, default=3.5, help="largest resolution factor of --lowres-prob")
    ap.add_argument("--clip", type=float, default=1.0, help="grad-norm clip (0 = off)")
    a = ap.parse_args()
    if a.halve_every <= 0:
        a.halve_every = max(1, a.steps // 5)

    run_dir = os.path.join(HERE, "runs", a.name)
    os.makedirs(run_dir, exist_ok=True)
    last = os.path.join(run_dir, "last.pt")
    dev = torch.device("cuda" if (a.device == "auto" and torch.cuda.is_available()) else
                       ("cpu" if a.device == "auto" else a.device))
    torch.use_deterministic_algorithms(True, warn_only=dev.type == "cuda")
    torch.manual_seed(a.seed)

    cfg = CONFIGS[a.config]()
    if a.cfg_json:
        cfg = SwinUNetConfig(**{**cfg.to_dict(), **json.loads(a.cfg_json)})
    step0 = 0
    ck = None
    if a.resume and os.path.exists(last):
        ck = torch.load(last, map_location="cpu", weights_only=False)
        cfg = SwinUNetConfig(**ck["cfg"])
        step0 = ck["step"]
    model = SwinUNet(cfg).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=a.lr)
    best = float("inf")
    if ck is not None:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        torch.set_rng_state(ck["torch_rng"])
        if dev.type == "cuda" and ck.get("cuda_rng") is not None:
            torch.cuda.set_rng_state(ck["cuda_rng"])
        best = ck.get("best_val", best)
        print(f"resumed from {last} at step {step0}", flush=True)
    elif a.init:
        ini = torch.load(a.init, map_location="cpu", weights_only=False)
        if ini["cfg"] != cfg.to_dict():
            raise SystemExit(f"--init {a.init}: its config differs from --config/--cfg-json")
        model.load_state_dict(ini["model"])
        print(f"initialized weights from {a.init} (step {ini.get('step')}); fresh optimizer", flush=True)
    json.dump({**vars(a), "cfg": cfg.to_dict(), "params": count_params(model)},
              open(os.path.join(run_dir, "args.json"), "w"), indent=1)

    root = D.data_root(a.data)
    sources = D.load_sources(root, [r for r in a.region_refs.split(",") if r])
    split = D.make_split(sources)
    json.dump(split, open(os.path.join(run_dir, "split.json"), "w"), indent=1)
    tr_src = D.apply_split(sources, split, "train")
    if a.only_sources:
        tr_src = {k: v for k, v in tr_src.items() if k in a.only_sources.split(",")}
    weights = {**D.SOURCE_WEIGHTS, "region-reference": a.region_weight}
    for spec in a.source_weight:
        name, w = spec.split("=")
        if name not in weights:
            ap.error(f"--source-weight: unknown source {name!r} (known: {', '.join(sorted(weights))})")
        weights[name] = float(w)
    train = D.PairSampler(tr_src, weights=weights, shift_px=a.shift_px, min_shift_px=a.min_shift_px,
                          rot_uniform_prob=a.rot_uniform_prob,
                          lowres_prob=a.lowres_prob, lowres_max=a.lowres_max)
    D.PHOTO_SCALE[0] = 1.0
    val = build_val(a, sources, split)
    print(f"params {count_params(model)}  cfg {cfg.to_dict()}", flush=True)
    print(f"val crops: {len(val)}", flush=True)

    log_path = os.path.join(run_dir, "log.csv")
    if not (a.resume and os.path.exists(log_path)):
        with open(log_path, "w", newline="") as f:
            csv.DictWriter(f, FIELDS).writeheader()
    else:  # drop rows past the checkpoint (a crash after the last checkpoint)
        rows = [r for r in csv.DictReader(open(log_path)) if int(r["step"]) <= step0]
        with open(log_path, "w", newline="") as f:
            w = csv.DictWriter(f, FIELDS); w.writeheader(); w.writerows(rows)

    t0 = time.time()
    wall_prev = ck.get("wall_s", 0.0) if ck else 0.0

    def save(step, path):
        torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "step": step,
                    "cfg": cfg.to_dict(), "torch_rng": torch.get_rng_state(),
                    "cuda_rng": torch.cuda.get_rng_state() if dev.type == "cuda" else None, "best_val": best,
                    "args": vars(a), "wall_s": wall_prev + time.time() - t0}, path + ".tmp")
        os.replace(path + ".tmp", path)

    run_l, run_a, run_n, run_v = [], [], [], []
    model.train()
    if step0 == 0:
        v = validate(model, val)
        print(f"step 0 val {v}", flush=True)
    step = step0
    while step < a.steps:
        rng = np.random.default_rng([a.seed, step])
        train.difficulty = difficulty(step, a)
        D.PHOTO_SCALE[0] = a.photo_min + (1.0 - a.photo_min) * train.difficulty
        s = train.sample(rng)
        x1, x2, i1, i2 = D.to_torch(s, dev)
        for g in opt.param_groups:
            g["lr"] = lr_at(step, a)
        f = model(torch.cat([x1, x2]), train_stride8=True)
        loss, st = pair_loss(f[:1], f[1:], i1, i2, return_stats=True)
        wn = aux_w(step, a)
        nce = dense_info_nce(f[:1], f[1:], i1, i2)
        total = loss + wn * nce if wn > 0 else loss
        if a.var_w > 0 or a.cov_w > 0:
            v1, c1 = variance_cov_reg(f[:1]); v2, c2 = variance_cov_reg(f[1:])
            total = total + a.var_w * 0.5 * (v1 + v2) + a.cov_w * 0.5 * (c1 + c2)
            run_v.append(0.5 * (v1 + v2).item())
        if torch.isfinite(total) and loss.requires_grad:
            opt.zero_grad(set_to_none=True)
            total.backward()
            if a.clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), a.clip)
            opt.step()
            run_l.append(loss.item()); run_a.append(st["acc1"]); run_n.append(nce.item())
        step += 1
        run_l, run_a, run_n, run_v = run_l[-100:], run_a[-100:], run_n[-100:], run_v[-100:]
        do_val = step % a.val_every == 0 or step == a.steps
        if step % 25 == 0 or do_val:
            wall = wall_prev + time.time() - t0
            row = {"step": step, "wall_s": f"{wall:.1f}", "lr": f"{lr_at(step - 1, a):.2e}", "aux_w": f"{aux_w(step - 1, a):.3f}",
                   "train_loss": f"{np.mean(run_l):.4f}" if run_l else "",
                   "train_acc1": f"{np.mean(run_a):.4f}" if run_a else "",
                   "train_nce": f"{np.mean(run_n):.4f}" if run_n else "",
                   "train_var": f"{np.mean(run_v):.4f}" if run_v else "", "difficulty": f"{difficulty(step - 1, a):.2f}"}
            if do_val:
                v = validate(model, val)
                row.update({"val_all_loss": f"{v['all/loss']:.4f}", "val_all_acc1": f"{v['all/acc1']:.4f}",
                            "val_all_acc0": f"{v['all/acc0']:.4f}", "val_all_mutual": f"{v['all/mutual_exact']:.4f}"})
                for g, k in (("akagi-uav-satellite", "akagi"), ("srif-optical-optical", "srif"), ("other", "other")):
                    if f"{g}/loss" in v:
                        row[f"val_{k}_loss"] = f"{v[g + '/loss']:.4f}"
                        row[f"val_{k}_acc1"] = f"{v[g + '/acc1']:.4f}"
                if v["all/loss"] < best:
                    best = v["all/loss"]
                    save(step, os.path.join(run_dir, "best.pt"))
            with open(log_path, "a", newline="") as fh:
                csv.DictWriter(fh, FIELDS).writerow(row)
            print(" ".join(f"{k}={v}" for k, v in row.items() if v != ""), flush=True)
            if do_val:
                plot(run_dir)
        stop = a.max_minutes > 0 and (time.time() - t0) > a.max_minutes * 60
        if step % a.ckpt_every == 0 or step == a.steps or stop:
            save(step, last)
        if stop:
            print(f"stopping at step {step} (max-minutes)", flush=True)
            break
    plot(run_dir)
    print("done", flush=True)


if __name__ == "__main__":
    main()

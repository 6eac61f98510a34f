"""One GPU training run on a fixed wall-clock budget, from the repository root of a machine lent
for about 15 minutes (one H100-class GPU, 16 cores, no network):

    python training/gpu/run.py --out OUT                  # ~5.5 min local, ~2 min global head, export
    python training/gpu/run.py --out OUT --smoke          # CPU, a few steps (training tests)

It fine-tunes the shipped local descriptor (`training/checkpoints/ship_v8`, the `shipped` config:
3.22 M parameters, 224² input) with the ship_v8 recipe (the CurriculumLoc loss with the InfoNCE
term, the anti-collapse terms, Brighton's orthophoto as a region reference at weight 1.5), but on
a batch of pairs per step instead of one: bfloat16 autocast on the GPU, the batch as large as fits
(halved on out-of-memory, from --batch), pairs drawn by --workers processes. The data is the
packed folder (`training/gpu/pack.py`, carried to the machine), else the shared data root. Then
it trains the NetVLAD head on the new features (CPU, --global-minutes) and exports the ONNX.

OUT gets at most 8 files of at most 16 MiB each (what comes back from that machine):
  args.json      the run's settings, the model's parameter count, the device, the batch used
  log.csv        train loss / accuracy every 10 steps, validation at the start and the end
  curves.png     the curves of log.csv
  val.json       the held-out validation before and after (akagi, srif, other)
  local.pt       the fine-tuned local descriptor (fp32 weights, train_local.py's format)
  global.pt      its NetVLAD head (train_global.py's format)
  candidate.onnx the model to judge (fp16-stored weights), as export_onnx.py writes it, its
                 shape arithmetic not folded (onnxscript may be missing there): fold it here
                 with training/simplify_onnx.py before it ships

The candidate is judged here afterwards by the rule in training/STATUS.md ("GPU run"), written
before any run: training/eval_pipeline.sh on candidate.onnx, and the held-out pair metrics.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time

import numpy as np

os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
TRAINING = os.path.dirname(HERE)
sys.path.insert(0, TRAINING)
import train_local as TL  # noqa: E402
from skyloc_train import data as D  # noqa: E402
from skyloc_train.loss import dense_info_nce, pair_loss, variance_cov_reg  # noqa: E402
from skyloc_train.swin_unet import CONFIGS, SwinUNet, count_params  # noqa: E402

#: The shipped model's checkpoints: the start of the run, and the fallback global head.
SHIP = os.path.join(TRAINING, "checkpoints", "ship_v8")

#: ship_v8's recipe (checkpoints/ship_v8/args.json) where it applies per pair.
RECIPE = dict(lr=1e-4, warmup=50, aux_nce=1.0, photo_min=0.3, var_w=1.0, cov_w=0.04, shift_px=72.0,
              region_refs="brighton-beach", region_weight=1.5, clip=1.0, val_n=12)
#: Geometric difficulty: ship_v8's curriculum (--curriculum-frac 20 over its steps) stayed below
#: 0.05; a time-budgeted run holds it at its mean.
DIFFICULTY = 0.025


class Pairs(torch.utils.data.IterableDataset):
    """Training pairs k = worker, worker + W, … drawn as train_local.py draws pair k
    (numpy Generator(seed, k)), at a fixed difficulty."""

    def __init__(self, sampler, seed):
        self.sampler, self.seed = sampler, seed

    def __iter__(self):
        info = torch.utils.data.get_worker_info()
        k, step = (info.id, info.num_workers) if info else (0, 1)
        self.sampler.difficulty = DIFFICULTY
        D.PHOTO_SCALE[0] = RECIPE["photo_min"] + (1.0 - RECIPE["photo_min"]) * DIFFICULTY
        while True:
            yield self.sampler.sample(np.random.default_rng([self.seed, k]))
            k += step


def batch_loss(model, batch, dev, amp):
    """The mean over the batch's pairs of train_local.py's per-pair objective; (total, loss, acc1)."""
    x = torch.cat([torch.from_numpy(s.img1)[None] for s in batch] + [torch.from_numpy(s.img2)[None] for s in batch]).to(dev)
    with torch.autocast(device_type=dev.type, dtype=torch.bfloat16, enabled=amp):
        f = model(x, train_stride8=True)
    f = f.float()
    n = len(batch)
    totals, losses, accs = [], [], []
    for b, s in enumerate(batch):
        f1, f2 = f[b:b + 1], f[n + b:n + b + 1]
        i1, i2 = torch.from_numpy(s.idx1).to(dev), torch.from_numpy(s.idx2).to(dev)
        loss, st = pair_loss(f1, f2, i1, i2, return_stats=True)
        total = loss + RECIPE["aux_nce"] * dense_info_nce(f1, f2, i1, i2)
        v1, c1 = variance_cov_reg(f1)
        v2, c2 = variance_cov_reg(f2)
        total = total + RECIPE["var_w"] * 0.5 * (v1 + v2) + RECIPE["cov_w"] * 0.5 * (c1 + c2)
        if torch.isfinite(total) and loss.requires_grad:
            totals.append(total)
            losses.append(loss.item())
            accs.append(st["acc1"])
    if not totals:
        return None, float("nan"), float("nan")
    return torch.stack(totals).mean(), float(np.mean(losses)), float(np.mean(accs))


def val_row(step, wall, v, train_loss=float("nan")):
    """A log.csv row (train_local.py's fields) of validation results `v`."""
    row = {"step": step, "wall_s": f"{wall:.1f}", "train_loss": f"{train_loss:.4f}",
           "val_all_loss": f"{v['all/loss']:.4f}", "val_all_acc1": f"{v['all/acc1']:.4f}",
           "val_all_acc0": f"{v['all/acc0']:.4f}", "val_all_mutual": f"{v['all/mutual_exact']:.4f}"}
    for g, k in (("akagi-uav-satellite", "akagi"), ("srif-optical-optical", "srif"), ("other", "other")):
        row[f"val_{k}_loss"] = f"{v.get(g + '/loss', float('nan')):.4f}"
        row[f"val_{k}_acc1"] = f"{v.get(g + '/acc1', float('nan')):.4f}"
    return row


def fit_batch(model, opt, batches, dev, amp, want):
    """The largest batch ≤ `want` whose step fits in memory (halving on out-of-memory)."""
    b = want
    while b > 1:
        try:
            total, _, _ = batch_loss(model, [next(batches) for _ in range(b)], dev, amp)
            opt.zero_grad(set_to_none=True)
            total.backward()
            opt.zero_grad(set_to_none=True)
            return b
        except torch.cuda.OutOfMemoryError:
            torch.cuda.empty_cache()
            b //= 2
    return 1


def train(a, dev, out):
    """Fine-tunes ship_v8 for `a.minutes` (or `a.steps`); writes local.pt, log.csv, val.json."""
    torch.manual_seed(a.seed)
    ini = torch.load(os.path.join(SHIP, "weights.pt"), map_location="cpu", weights_only=False)
    cfg = CONFIGS["shipped"]()
    if ini["cfg"] != cfg.to_dict():
        raise SystemExit("ship_v8's config is not the shipped one")
    model = SwinUNet(cfg).to(dev)
    model.load_state_dict(ini["model"])
    opt = torch.optim.Adam(model.parameters(), lr=RECIPE["lr"])
    root = a.data
    sources = D.load_sources(root, RECIPE["region_refs"].split(","))
    split = D.make_split(sources)
    weights = {**D.SOURCE_WEIGHTS, "region-reference": RECIPE["region_weight"]}
    sampler = D.PairSampler(D.apply_split(sources, split, "train"), weights=weights, shift_px=RECIPE["shift_px"])
    val = TL.build_val(argparse.Namespace(val_n=a.val_n, shift_px=RECIPE["shift_px"]), sources, split)
    loader = torch.utils.data.DataLoader(Pairs(sampler, a.seed), batch_size=None, num_workers=a.workers,
                                         prefetch_factor=8 if a.workers else None, persistent_workers=a.workers > 0)
    pairs = iter(loader)
    amp = dev.type == "cuda"
    batch = fit_batch(model, opt, pairs, dev, amp, a.batch) if dev.type == "cuda" else a.batch
    v0 = TL.validate(model, val)
    print(f"device {dev}, batch {batch}, params {count_params(model)}, val before {v0}", flush=True)
    log = open(os.path.join(out, "log.csv"), "w", newline="")
    w = csv.DictWriter(log, TL.FIELDS)
    w.writeheader()
    w.writerow(val_row(0, 0.0, v0))
    t0, step, run_l, run_a = time.time(), 0, [], []
    model.train()
    while True:
        elapsed = time.time() - t0
        if (a.steps and step >= a.steps) or (not a.steps and elapsed > a.minutes * 60):
            break
        for g in opt.param_groups:
            g["lr"] = RECIPE["lr"] * min(1.0, (step + 1) / RECIPE["warmup"])
        total, loss, acc = batch_loss(model, [next(pairs) for _ in range(batch)], dev, amp)
        if total is not None:
            opt.zero_grad(set_to_none=True)
            total.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), RECIPE["clip"])
            opt.step()
            run_l, run_a = (run_l + [loss])[-20:], (run_a + [acc])[-20:]
        step += 1
        if step % 10 == 0:
            w.writerow({"step": step, "wall_s": f"{time.time() - t0:.1f}", "lr": f"{RECIPE['lr']:.2e}",
                        "train_loss": f"{np.mean(run_l):.4f}", "train_acc1": f"{np.mean(run_a):.4f}",
                        "difficulty": f"{DIFFICULTY:.3f}"})
            log.flush()
            print(f"step {step} ({time.time() - t0:.0f} s) loss {np.mean(run_l):.4f} acc1 {np.mean(run_a):.4f}", flush=True)
    v1 = TL.validate(model, val)
    w.writerow(val_row(max(step, 1), time.time() - t0, v1, float(np.mean(run_l or [float("nan")]))))
    log.close()
    torch.save({"model": {k: v.cpu() for k, v in model.state_dict().items()}, "cfg": cfg.to_dict(), "step": step},
               os.path.join(out, "local.pt"))
    json.dump({"before": v0, "after": v1, "steps": step, "batch": batch, "seconds": time.time() - t0},
              open(os.path.join(out, "val.json"), "w"), indent=1)
    return {"steps": step, "batch": batch, "params": count_params(model), "train_seconds": time.time() - t0}


def run(cmd, what):
    print(f"{what}: {' '.join(cmd)}", flush=True)
    subprocess.run(cmd, check=True, cwd=os.path.dirname(TRAINING))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output folder (at most 8 files)")
    ap.add_argument("--minutes", type=float, default=5.5, help="local training budget (wall clock)")
    ap.add_argument("--global-minutes", type=float, default=1.0, help="NetVLAD head training budget (CPU; its PCA init comes first)")
    ap.add_argument("--batch", type=int, default=64, help="pairs per step: the most tried on a GPU")
    ap.add_argument("--workers", type=int, default=max(0, min(14, (os.cpu_count() or 2) - 2)))
    ap.add_argument("--data", default=None, help="default: training/gpu/pack if packed, else the data root")
    ap.add_argument("--seed", type=int, default=9)
    ap.add_argument("--val-n", type=int, default=RECIPE["val_n"])
    ap.add_argument("--steps", type=int, default=0, help="stop after this many steps instead (0: by time)")
    ap.add_argument("--smoke", action="store_true", help="CPU, 2 steps of 2 pairs, 3 validation crops, 1 global step")
    a = ap.parse_args()
    if a.smoke:
        a.steps, a.batch, a.workers, a.val_n, a.global_minutes = 2, 2, 0, 3, 0.05
    packed = os.path.join(HERE, "pack")
    a.data = a.data or (packed if os.path.isdir(packed) else D.data_root(None))
    dev = torch.device("cuda" if torch.cuda.is_available() and not a.smoke else "cpu")
    os.makedirs(a.out, exist_ok=True)
    t0 = time.time()
    info = train(a, dev, a.out)
    TL.plot(a.out)
    py = sys.executable
    glob_name = f"gpu_glob_{os.getpid()}"
    env_threads = str(os.cpu_count() or 1)
    os.environ["SKYLOC_TRAIN_THREADS"] = env_threads
    try:
        run([py, os.path.join(TRAINING, "train_global.py"), "--local-ckpt", os.path.join(a.out, "local.pt"),
             "--name", glob_name, "--level", "3", "--steps", "1" if a.smoke else "400", "--data", a.data,
             "--max-minutes", str(a.global_minutes), "--region-refs", RECIPE["region_refs"],
             "--pca-batches", "1" if a.smoke else "6", "--val-every", "1000000"], "global head")
        src = os.path.join(TRAINING, "runs", glob_name)
        os.replace(os.path.join(src, "last.pt"), os.path.join(a.out, "global.pt"))
        import shutil
        shutil.rmtree(src, ignore_errors=True)
        global_from = "trained on the new features"
    except (subprocess.CalledProcessError, OSError) as e:
        print(f"global head failed ({e}); the shipped head is exported instead", flush=True)
        import shutil
        shutil.copyfile(os.path.join(SHIP, "glob_v8_l3.pt"), os.path.join(a.out, "global.pt"))
        global_from = "the shipped head (training it failed)"
    run([py, os.path.join(TRAINING, "export_onnx.py"), "--ckpt", os.path.join(a.out, "local.pt"),
         "--global-ckpt", os.path.join(a.out, "global.pt"), "--out", os.path.join(a.out, "candidate.onnx"),
         "--no-golden", "--fp16-weights", "--no-simplify"], "export")  # onnxscript may be missing there
    json.dump({**vars(a), **info, "device": str(dev), "gpu": torch.cuda.get_device_name() if dev.type == "cuda" else None,
               "recipe": RECIPE, "difficulty": DIFFICULTY, "global_head": global_from, "total_seconds": time.time() - t0},
              open(os.path.join(a.out, "args.json"), "w"), indent=1)
    files = sorted(os.listdir(a.out))
    big = [f for f in files if os.path.getsize(os.path.join(a.out, f)) > 16 * 1024 * 1024]
    print(f"done in {time.time() - t0:.0f} s: {', '.join(files)}", flush=True)
    if len(files) > 8 or big:
        raise SystemExit(f"OUT must hold at most 8 files of at most 16 MiB: {files}, too big: {big}")


if __name__ == "__main__":
    main()

"""Packs the training data a GPU run needs into one git-ignored folder (default training/gpu/pack,
at most 50 MB, and no more than fits beside the repository's tracked files in the 64 MiB that
reach the GPU machine), laid out as the shared data root is, so that `--data training/gpu/pack` reads it
unchanged: only the repository (with that folder carried) reaches the GPU machine, `../shared`
does not.

Every image the training sources read (skyloc_train.data.load_sources, with the region
references the shipped recipe adds) is re-encoded as JPEG under its own name (the readers sniff
the format, not the extension), or kept as it is where that is smaller (a JPEG source); change
masks stay lossless PNG, and the sources' metadata files (homographies, pair lists, affine ground
truth) are copied. Pixel sizes are kept, so every ground-truth transform still holds. Where the
whole does not fit, the JPEG quality is lowered and srif's training pairs thinned (LADDER); the
step used is written to pack.json. Nothing of this folder is ever committed: it is the
third-party data, recompressed, for one machine's run.

    python training/gpu/pack.py                    # all sources -> training/gpu/pack
    python training/gpu/pack.py --max-mb 25
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys

import cv2

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
from skyloc_train import data as D  # noqa: E402

#: Region references the shipped recipe trains on (train_local.py --region-refs).
REGION_REFS = ("brighton-beach",)
#: Metadata files of the pair sources, relative to the data root (glob patterns).
METADATA = ("pairs/akagi-uav-satellite/homographies.json", "pairs/srif-optical-optical/pairs.csv",
            "pairs/srif-optical-optical/Optical-Optical/gt_*.txt", "pairs/skoltech-uav-satellite-kpts/homography_fit.json",
            "pairs/fotbcd-ign-orthophoto/pairs.csv", "pairs/levir-cd-samples/pairs.csv",
            "pairs/xbd-joplin-samples/pairs.csv")


#: The largest source, srif (400 aerial JPEGs, 28 MB, already compact), keeps its held-out pairs
#: (1-40) and every `stride`-th training pair; (JPEG quality, stride), tried in order until the
#: folder fits.
LADDER = ((85, 1), (80, 1), (75, 2), (75, 3), (70, 3), (65, 4))
SRIF = "pairs/srif-optical-optical/pairs.csv"


def default_max_mb() -> float:
    """What fits beside the repository's tracked files in the 64 MiB that reach the GPU machine
    (2 MB kept spare)."""
    repo = os.path.dirname(os.path.dirname(HERE))
    try:
        names = subprocess.run(["git", "ls-files", "-z"], cwd=repo, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return 25.0
    tracked = sum(os.path.getsize(os.path.join(repo, n)) for n in names.decode().split("\0") if n and os.path.isfile(os.path.join(repo, n)))
    return (64 * 1024 * 1024 - tracked) / 1e6 - 2.0


def kept_srif(row, stride: int) -> bool:
    """Whether srif pair `row` is packed: the held-out ones, and every `stride`-th other."""
    k = int(row["pair"])
    return k <= 40 or k % stride == 0


def files_of(root: str, stride: int = 1):
    """(images, masks): every file the sources read, as paths relative to `root` (srif thinned
    by `stride`)."""
    images, masks = set(), set()
    dropped = {os.path.relpath(os.path.join(root, "pairs/srif-optical-optical", r[k]), root)
               for r in csv.DictReader(open(os.path.join(root, SRIF))) if not kept_srif(r, stride)
               for k in ("image1", "image2")}
    for specs in D.load_sources(root, REGION_REFS).values():
        for s in specs:
            if os.path.relpath(s.a, root) in dropped:
                continue
            images.update({os.path.relpath(s.a, root), os.path.relpath(s.b, root)})
            if s.change:
                masks.add(os.path.relpath(s.change, root))
    return sorted(images - masks), sorted(masks)


def pack(src: str, out: str, quality: int, stride: int = 1) -> int:
    """Writes the packed folder `out` from data root `src` (JPEG `quality`, srif's training
    pairs thinned by `stride`); returns its size in bytes."""
    import glob
    if os.path.exists(out):
        shutil.rmtree(out)
    images, masks = files_of(src, stride)
    for rel in images + masks:
        os.makedirs(os.path.dirname(os.path.join(out, rel)), exist_ok=True)
    for rel in images:
        img = cv2.imread(os.path.join(src, rel), cv2.IMREAD_COLOR)
        if img is None:
            raise SystemExit(f"cannot read {rel}")
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise SystemExit(f"cannot encode {rel}")
        # An image already coded more compactly (a JPEG source) is kept as it is.
        if len(buf) < os.path.getsize(os.path.join(src, rel)):
            open(os.path.join(out, rel), "wb").write(buf.tobytes())
        else:
            shutil.copyfile(os.path.join(src, rel), os.path.join(out, rel))
    for rel in masks:
        m = cv2.imread(os.path.join(src, rel), cv2.IMREAD_GRAYSCALE)
        ok, buf = cv2.imencode(".png", m, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        open(os.path.join(out, rel), "wb").write(buf.tobytes())
    for pattern in METADATA:
        for p in glob.glob(os.path.join(src, pattern)):
            rel = os.path.relpath(p, src)
            os.makedirs(os.path.dirname(os.path.join(out, rel)), exist_ok=True)
            shutil.copyfile(p, os.path.join(out, rel))
    rows = list(csv.DictReader(open(os.path.join(src, SRIF))))
    with open(os.path.join(out, SRIF), "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(r for r in rows if kept_srif(r, stride))
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(out) for f in fs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=None, help="data root (default $SKYLOC_DATA or /work/shared/data)")
    ap.add_argument("--out", default=os.path.join(HERE, "pack"))
    ap.add_argument("--max-mb", type=float, default=None,
                    help="the folder's budget, MB (default: what fits beside the tracked files in 64 MiB, at most 50)")
    a = ap.parse_args()
    budget = min(50.0, a.max_mb or default_max_mb())
    src = D.data_root(a.data)
    for quality, stride in LADDER:
        size = pack(src, a.out, quality, stride)
        n = sum(len(v) for v in D.load_sources(a.out, REGION_REFS).values())
        print(f"{a.out}: {size / 1e6:.1f} MB at JPEG quality {quality}, srif training pairs 1 in {stride}: "
              f"{n} pair specs readable (budget {budget:.1f} MB)", flush=True)
        if size <= budget * 1e6:
            json.dump({"quality": quality, "srif_stride": stride, "bytes": size, "pair_specs": n},
                      open(os.path.join(a.out, "pack.json"), "w"))
            return
    raise SystemExit(f"no step of the ladder fits {budget:.1f} MB")


if __name__ == "__main__":
    main()

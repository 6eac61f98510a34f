"""Training / validation pairs with known pixel correspondence (spec §3, adapted to our data).

Every source is reduced to the same form: two images A and B, a 3x3 homography ``H_ab`` that maps
A pixel coordinates to B pixel coordinates (0-based, integer = pixel centre, OpenCV convention),
and validity masks for A and B (image padding and labelled change are 0).

A training sample is two 224x224 crops built as homographies:
    crop1 -> A  :  H1  = T(cA) R(r1) S(s1) T(-c0)                (random centre, rotation, scale)
    crop2 -> B  :  H2  = H_ab H1 G                              (G: random rotation incl. 360°,
                                                                 scale, tilt, shift about c0)
so a crop-1 pixel p corresponds to crop-2 pixel G^-1 p.  Correspondences are taken at every
stride-8 cell of crop 1 (p = 8 (j, i) + 3.5), kept if both ends are valid, and mapped to the
nearest crop-2 cell round((p2 - 3.5) / 8) (spec §3.3, step 8).  A sample with fewer than 128
correspondences is redrawn (spec §3.3, step 9).

Data is read by path from SKYLOC_DATA (default /work/shared/data); nothing is copied.
UAV query photos of brighton-beach, aero-vloc-sample and ortholoc-demo are never read here.
"""
from __future__ import annotations

import csv
import glob
import json
import math
import os
from dataclasses import dataclass
from typing import Sequence, Dict, List, Optional

import cv2
import numpy as np
import torch

cv2.setNumThreads(0)

MEAN = np.array([0.559, 0.573, 0.555], np.float32)
STD = np.array([0.185, 0.172, 0.176], np.float32)
CROP = 224
STRIDE = 8


def data_root(override: Optional[str] = None) -> str:
    return override or os.environ.get("SKYLOC_DATA", "/work/shared/data")


@dataclass
class PairSpec:
    source: str
    name: str
    a: str            # path of image A
    b: str            # path of image B
    H_ab: np.ndarray  # 3x3 float64, A px -> B px
    change: Optional[str] = None   # change mask path (A frame == B frame, co-registered)
    change_thr: int = 128
    pad_b: bool = False            # B has black padding (mask near-black pixels)
    pad_a: bool = False
    synthetic: bool = False        # A == B, geometry/photometry purely synthetic


# ----------------------------------------------------------------------------- sources

def _ident():
    return np.eye(3)


def load_sources(root: str, region_refs: Sequence[str] = ()) -> Dict[str, List[PairSpec]]:
    """All pair sources. `region_refs` names data folders whose reference imagery (never their
    UAV query photos) is added as its own synthetic-homography source "region-reference": the
    reference map a deployment localizes against is always available for self-supervised
    adaptation."""
    P = os.path.join(root, "pairs")
    out: Dict[str, List[PairSpec]] = {}

    # akagi: UAV (A) -> satellite (B), fitted homographies; reliable only
    d = os.path.join(P, "akagi-uav-satellite")
    lst = []
    for e in json.load(open(os.path.join(d, "homographies.json"))):
        if not e["reliable"]:
            continue
        lst.append(PairSpec("akagi-uav-satellite", str(e["pair"]), os.path.join(d, e["uav"]),
                            os.path.join(d, e["sat"]), np.array(e["H_uav_to_sat"], np.float64)))
    out["akagi-uav-satellite"] = lst

    # srif: image1 -> image2 affine GT, image2 has black padding
    d = os.path.join(P, "srif-optical-optical")
    lst = []
    for r in csv.DictReader(open(os.path.join(d, "pairs.csv"))):
        M = np.loadtxt(os.path.join(d, r["gt"])).reshape(2, 3)
        H = np.vstack([M, [0, 0, 1]])
        lst.append(PairSpec("srif-optical-optical", r["pair"], os.path.join(d, r["image1"]),
                            os.path.join(d, r["image2"]), H, pad_b=True))
    out["srif-optical-optical"] = lst

    # skoltech: pair 1 only (aer_1 -> sat_1), aerial has black padding
    d = os.path.join(P, "skoltech-uav-satellite-kpts")
    j = json.load(open(os.path.join(d, "homography_fit.json")))
    out["skoltech-uav-satellite-kpts"] = [PairSpec(
        "skoltech-uav-satellite-kpts", "1", os.path.join(d, "aer_1.png"), os.path.join(d, "sat_1.png"),
        np.array(j["H_aer1_to_sat1"], np.float64), pad_a=True)]

    # co-registered change-detection pairs (identity), masking labelled change
    d = os.path.join(P, "fotbcd-ign-orthophoto")
    lst = []
    for r in csv.DictReader(open(os.path.join(d, "pairs.csv"))):
        ch = os.path.join(d, r["label"]) if r.get("label") else None
        lst.append(PairSpec("fotbcd-ign-orthophoto", r["name"], os.path.join(d, r["before"]),
                            os.path.join(d, r["after"]), _ident(), change=ch))
    out["fotbcd-ign-orthophoto"] = lst

    d = os.path.join(P, "levir-cd-samples")
    lst = []
    for r in csv.DictReader(open(os.path.join(d, "pairs.csv"))):
        lst.append(PairSpec("levir-cd-samples", os.path.basename(r["A"]), os.path.join(d, r["A"]),
                            os.path.join(d, r["B"]), _ident(), change=os.path.join(d, r["label"])))
    out["levir-cd-samples"] = lst

    d = os.path.join(P, "dsifn-cd-samples")
    out["dsifn-cd-samples"] = [
        PairSpec("dsifn-cd-samples", os.path.basename(a), a, os.path.join(d, "B", os.path.basename(a)),
                 _ident(), change=os.path.join(d, "label", os.path.basename(a)))
        for a in sorted(glob.glob(os.path.join(d, "A", "*.png")))]

    d = os.path.join(P, "xbd-joplin-samples")
    out["xbd-joplin-samples"] = [
        PairSpec("xbd-joplin-samples", os.path.basename(r["pre"]), os.path.join(d, r["pre"]),
                 os.path.join(d, r["post"]), _ident())
        for r in csv.DictReader(open(os.path.join(d, "pairs.csv")))]

    d = os.path.join(P, "whu-cd-samples")
    out["whu-cd-samples"] = [PairSpec("whu-cd-samples", "000121", os.path.join(d, "prev/000121.png"),
                                      os.path.join(d, "curr/000121.png"), _ident(),
                                      change=os.path.join(d, "label/000121.png"))]

    d = os.path.join(P, "cdd-season-varying-sample")
    out["cdd-season-varying-sample"] = [PairSpec(
        "cdd-season-varying-sample", "00000", os.path.join(d, "A_00000.jpg"), os.path.join(d, "B_00000.jpg"),
        _ident(), change=os.path.join(d, "OUT_00000.jpg"))]
    # puerto-rico-ey2024-sample is ~12 px misregistered: not used for local training.

    # ortholoc DOP vs cross-date xDOP: same georeference (origin offset 0.04 px) -> identity
    d = os.path.join(root, "ortholoc-demo", "reference")
    out["ortholoc-dop-xdop"] = [PairSpec("ortholoc-dop-xdop", "urban_residential",
                                         os.path.join(d, "urban_residential_DOP.tif"),
                                         os.path.join(d, "urban_residential_xDOP.tif"), _ident())]

    # synthetic homography pairs from reference imagery (map tiles / orthophotos only)
    lst = []
    for f in sorted(glob.glob(os.path.join(root, "wildnav-turku", "map", "sat_map_*.png"))):
        lst.append(PairSpec("synthetic", "wildnav-turku/" + os.path.basename(f), f, f, _ident(), synthetic=True))
    for f in sorted(glob.glob(os.path.join(root, "aero-vloc-sample", "map", "*.png"))):
        lst.append(PairSpec("synthetic", "aero-vloc-sample/map/" + os.path.basename(f), f, f, _ident(), synthetic=True))
    for f in sorted(glob.glob(os.path.join(root, "ortholoc-demo", "reference", "*.tif"))):
        lst.append(PairSpec("synthetic", "ortholoc-demo/" + os.path.basename(f), f, f, _ident(), synthetic=True))
    out["synthetic"] = lst
    reg = []
    for name in region_refs:
        for f in sorted(glob.glob(os.path.join(root, name, "reference", "*.png"))):
            reg.append(PairSpec("synthetic", name + "/reference/" + os.path.basename(f), f, f, _ident(), synthetic=True))
    if reg:
        out["region-reference"] = reg
    return out


# ----------------------------------------------------------------------------- split

def make_split(sources: Dict[str, List[PairSpec]]) -> Dict[str, Dict[str, List[str]]]:
    """Validation held out by file: akagi every 3rd reliable pair (by sorted id), srif pairs 1-40
    (the pairs the issue's ORB/SIFT baseline used), fotbcd split == 'val' files, levir 'val_*'
    crop, synthetic tile wildnav sat_map_13."""
    split = {"train": {}, "val": {}}
    for src, lst in sources.items():
        names = [p.name for p in lst]
        if src == "akagi-uav-satellite":
            ids = sorted(names, key=int)
            val = [n for k, n in enumerate(ids) if k % 3 == 0]
        elif src == "srif-optical-optical":
            val = [n for n in names if int(n) <= 40]
        elif src == "fotbcd-ign-orthophoto":
            val = [n for n in names if "_val_" in n]
        elif src == "levir-cd-samples":
            val = [n for n in names if n.startswith("val_")]
        elif src == "synthetic":
            val = [n for n in names if n.endswith("sat_map_13.png")]
        else:
            val = []
        split["val"][src] = val
        split["train"][src] = [n for n in names if n not in val]
    return split


def apply_split(sources, split, part):
    return {s: [p for p in lst if p.name in set(split[part].get(s, []))] for s, lst in sources.items()}


# default sampling weights per source group (train)
SOURCE_WEIGHTS = {
    "akagi-uav-satellite": 0.20,
    "skoltech-uav-satellite-kpts": 0.03,
    "srif-optical-optical": 0.27,
    "fotbcd-ign-orthophoto": 0.07,
    "levir-cd-samples": 0.05,
    "dsifn-cd-samples": 0.03,
    "xbd-joplin-samples": 0.02,
    "whu-cd-samples": 0.02,
    "cdd-season-varying-sample": 0.02,
    "ortholoc-dop-xdop": 0.04,
    "synthetic": 0.25,
}


# ----------------------------------------------------------------------------- images

class ImageCache:
    def __init__(self):
        self.img: Dict[str, np.ndarray] = {}
        self.mask: Dict[tuple, np.ndarray] = {}

    def rgb(self, path: str) -> np.ndarray:
        if path not in self.img:
            from PIL import Image
            with Image.open(path) as pil:
                im = np.array(pil.convert("RGB"))
            if im.ndim == 2:
                im = np.stack([im] * 3, -1)
            im = np.ascontiguousarray(im[..., :3]).astype(np.uint8)
            self.img[path] = im
        return self.img[path]

    def valid(self, p: PairSpec, which: str) -> np.ndarray:
        key = (p.source, p.name, which)
        if key not in self.mask:
            im = self.rgb(p.a if which == "a" else p.b)
            m = np.ones(im.shape[:2], np.uint8)
            pad = p.pad_a if which == "a" else p.pad_b
            if pad:
                m = (im.max(-1) > 8).astype(np.uint8)
                m = cv2.erode(m, np.ones((7, 7), np.uint8))
            if p.change:
                ch = cv2.imread(p.change, cv2.IMREAD_GRAYSCALE)
                if ch.shape != m.shape:
                    ch = cv2.resize(ch, (m.shape[1], m.shape[0]), interpolation=cv2.INTER_NEAREST)
                chm = (ch >= p.change_thr).astype(np.uint8)
                chm = cv2.dilate(chm, np.ones((9, 9), np.uint8))
                m = m * (1 - chm)
            self.mask[key] = m
        return self.mask[key]


def normalize(img_u8: np.ndarray) -> np.ndarray:
    """HWC uint8 RGB -> CHW float32 normalized with the spec's mean/std (§1.1), RGB order."""
    x = img_u8.astype(np.float32) / 255.0
    x = (x - MEAN) / STD
    return np.ascontiguousarray(x.transpose(2, 0, 1))


# ----------------------------------------------------------------------------- geometry

def _T(tx, ty):
    return np.array([[1, 0, tx], [0, 1, ty], [0, 0, 1]], np.float64)


def _RS(theta, s):
    c, si = math.cos(theta) * s, math.sin(theta) * s
    return np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]], np.float64)


def _apply(H, pts):
    p = np.concatenate([pts, np.ones((pts.shape[0], 1))], 1) @ H.T
    return p[:, :2] / p[:, 2:3]


PHOTO_SCALE = [1.0]  # global multiplier of photometric strength (curriculum hook)


def photometric(img: np.ndarray, rng: np.random.Generator, strong: bool) -> np.ndarray:
    """Photometric + seasonal colour jitter on a uint8 RGB crop."""
    x = img.astype(np.float32) / 255.0
    k = (1.0 if strong else 0.5) * PHOTO_SCALE[0]
    # seasonal: hue rotation and saturation change in HSV
    if rng.random() < 0.8:
        hsv = cv2.cvtColor(x, cv2.COLOR_RGB2HSV)
        hsv[..., 0] = (hsv[..., 0] + rng.uniform(-40, 40) * k) % 360.0
        hsv[..., 1] = np.clip(hsv[..., 1] * math.exp(rng.uniform(-0.9, 0.4) * k), 0, 1)
        x = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    # per-channel gains (white balance / sensor), brightness, contrast, gamma
    x = x * np.exp(rng.uniform(-0.25, 0.25, 3) * k).astype(np.float32)
    mu = x.mean()
    x = (x - mu) * math.exp(rng.uniform(-0.5, 0.4) * k) + mu + rng.uniform(-0.15, 0.15) * k
    x = np.clip(x, 0, 1) ** math.exp(rng.uniform(-0.5, 0.5) * k)
    if rng.random() < 0.1 * PHOTO_SCALE[0]:
        x = np.repeat(x.mean(-1, keepdims=True), 3, -1)
    if rng.random() < 0.3:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.3, 1.5))
    if rng.random() < 0.3:
        x = x + rng.normal(0, rng.uniform(0.005, 0.03), x.shape).astype(np.float32)
    return (np.clip(x, 0, 1) * 255.0 + 0.5).astype(np.uint8)


LOWRES_MIN = 1.5


def degrade_resolution(img: np.ndarray, factor: float) -> np.ndarray:
    """`img` (uint8, square or not) as if imaged `factor` times coarser and upsampled back to its
    size: box-area downsampling, then bilinear upsampling, the way the runtime brings a coarse
    reference tile to the network input (`inference::preprocess`). Same shape and dtype; the
    geometry (and so every correspondence and validity mask) is unchanged."""
    h, w = img.shape[:2]
    small = (max(1, round(w / factor)), max(1, round(h / factor)))
    down = cv2.resize(img, small, interpolation=cv2.INTER_AREA)
    return cv2.resize(down, (w, h), interpolation=cv2.INTER_LINEAR)


@dataclass
class Sample:
    img1: np.ndarray  # CHW float32
    img2: np.ndarray
    idx1: np.ndarray  # flat cell indices in map 1 (h x w at stride 8)
    idx2: np.ndarray
    source: str
    name: str
    G: np.ndarray     # crop2 px -> crop1 px
    raw1: Optional[np.ndarray] = None
    raw2: Optional[np.ndarray] = None


def draw_shift(rng: np.random.Generator, shift_px: float, min_shift_px: float = 0.0) -> np.ndarray:
    """Relative shift (x, y) px of a pair's second crop: uniform in [-shift_px, shift_px]^2 outside
    the square max(|x|, |y|) < min_shift_px (rejection; with min_shift_px 0 exactly one draw, as
    before the flag existed, so old runs replay)."""
    sh = rng.uniform(-shift_px, shift_px, 2)
    while np.abs(sh).max() < min(min_shift_px, shift_px):
        sh = rng.uniform(-shift_px, shift_px, 2)
    return sh


class PairSampler:
    def __init__(self, sources: Dict[str, List[PairSpec]], weights: Optional[Dict[str, float]] = None,
                 crop: int = CROP, stride: int = STRIDE, min_corr: int = 128, rot360_prob: float = 0.5,
                 keep_raw: bool = False, shift_px: float = 16.0, rot_uniform_prob: Optional[float] = None,
                 min_shift_px: float = 0.0, lowres_prob: float = 0.0, lowres_max: float = 3.5):
        self.sources = {k: v for k, v in sources.items() if v}
        w = weights or SOURCE_WEIGHTS
        self.names = sorted(self.sources)
        ww = np.array([w.get(n, 0.02) for n in self.names], np.float64)
        self.p = ww / ww.sum()
        self.crop, self.stride, self.min_corr = crop, stride, min_corr
        self.rot360_prob = rot360_prob
        # When set: probability of a uniform relative rotation, whatever the difficulty.
        self.rot_uniform_prob = rot_uniform_prob
        # Relative shift range of crop 2 (px). Small shifts let the network match by position in
        # the crop (padding reveals it): ship_v1 (16 px) learned that shortcut.
        self.shift_px = shift_px
        # Smallest relative shift (px, largest of |x|, |y|, as the loss's safe radius measures it).
        # Below the safe radius (4 cells = 32 px) the same crop position is not a negative, so
        # pairs with smaller shifts still reward matching by position; 0 keeps old runs' draws.
        self.min_shift_px = min_shift_px
        # Probability that one crop of a pair (either, at random) is seen at a coarser ground
        # resolution: the runtime upsamples a 0.5 m/px orthophoto tile 2.8x to the network input
        # while the photo's view is sharp. 0 draws nothing, so old runs replay.
        self.lowres_prob = lowres_prob
        self.lowres_max = lowres_max
        self.cache = ImageCache()
        self.keep_raw = keep_raw
        self.difficulty = 1.0  # curriculum in [0, 1]: scales rotation / scale / tilt ranges
        h = crop // stride
        ii, jj = np.meshgrid(np.arange(h), np.arange(h), indexing="ij")
        self.cells = np.stack([jj.reshape(-1), ii.reshape(-1)], 1).astype(np.float64)  # (x=j, y=i)
        self.cell_px = self.cells * stride + (stride / 2 - 0.5)  # 8*c + 3.5

    def sample(self, rng: np.random.Generator, max_tries: int = 20) -> Sample:
        for _ in range(max_tries):
            src = self.names[rng.choice(len(self.names), p=self.p)]
            lst = self.sources[src]
            p = lst[rng.integers(len(lst))]
            s = self._try(p, rng)
            if s is not None:
                return s
        raise RuntimeError("could not draw a valid sample")

    def _try(self, p: PairSpec, rng: np.random.Generator) -> Optional[Sample]:
        A = self.cache.rgb(p.a)
        B = self.cache.rgb(p.b)
        mA = self.cache.valid(p, "a")
        mB = self.cache.valid(p, "b")
        c0 = (self.crop - 1) / 2.0
        hA, wA = A.shape[:2]
        # centre: a random valid A pixel mapping to a valid B pixel
        ys, xs = np.nonzero(mA[::4, ::4])
        if len(ys) == 0:
            return None
        for _ in range(10):
            k = rng.integers(len(ys))
            cA = np.array([[xs[k] * 4.0, ys[k] * 4.0]])
            cB = _apply(p.H_ab, cA)[0]
            if 0 <= cB[0] < B.shape[1] and 0 <= cB[1] < B.shape[0] and mB[int(cB[1]), int(cB[0])]:
                break
        else:
            return None
        smax = max(0.6, min(hA, wA) / self.crop)
        s1 = math.exp(rng.uniform(math.log(min(0.6, smax)), math.log(min(2.0, smax))))
        r1 = rng.uniform(0, 2 * math.pi)
        H1 = _T(cA[0, 0], cA[0, 1]) @ _RS(r1, s1) @ _T(-c0, -c0)
        # relative augmentation G (crop2 -> crop1)
        d = float(self.difficulty)
        u360, uth = rng.random(), rng.normal(0, 1)
        p360 = self.rot360_prob * d if self.rot_uniform_prob is None else self.rot_uniform_prob
        if u360 < p360:
            th = rng.uniform(0, 2 * math.pi)
        else:
            th = math.radians(uth * (10 + 10 * d))
        smax = math.log(2.0 if p.synthetic else 1.45) * (0.3 + 0.7 * d)
        sc = math.exp(rng.uniform(-smax, smax))
        tilt = np.eye(3)
        tmax = (0.8 if p.synthetic else 0.4) / self.crop * d
        tilt[2, 0], tilt[2, 1] = rng.uniform(-tmax, tmax, 2)
        sh = draw_shift(rng, self.shift_px, self.min_shift_px)
        G = _T(c0 + sh[0], c0 + sh[1]) @ _RS(th, sc) @ tilt @ _T(-c0, -c0)
        H2 = p.H_ab @ H1 @ G
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        sz = (self.crop, self.crop)
        c1 = cv2.warpPerspective(A, H1, sz, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        c2 = cv2.warpPerspective(B, H2, sz, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        v1 = cv2.warpPerspective(mA, H1, sz, flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderValue=0)
        v2 = cv2.warpPerspective(mB, H2, sz, flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderValue=0)
        # correspondences at stride 8
        p1 = self.cell_px
        p2 = _apply(np.linalg.inv(G), p1)
        r1i = np.clip(np.round(p1).astype(int), 0, self.crop - 1)
        ok = v1[r1i[:, 1], r1i[:, 0]] > 0
        inside = (p2[:, 0] >= 0) & (p2[:, 0] <= self.crop - 1) & (p2[:, 1] >= 0) & (p2[:, 1] <= self.crop - 1)
        ok &= inside
        r2i = np.clip(np.round(p2).astype(int), 0, self.crop - 1)
        ok &= v2[r2i[:, 1], r2i[:, 0]] > 0
        h = self.crop // self.stride
        q = np.round((p2 - (self.stride / 2 - 0.5)) / self.stride).astype(int)
        ok &= (q[:, 0] >= 0) & (q[:, 0] < h) & (q[:, 1] >= 0) & (q[:, 1] < h)
        if ok.sum() < self.min_corr:
            return None
        idx1 = np.nonzero(ok)[0]
        idx2 = q[ok, 1] * h + q[ok, 0]
        if self.lowres_prob > 0 and rng.random() < self.lowres_prob:
            f = math.exp(rng.uniform(math.log(LOWRES_MIN), math.log(self.lowres_max)))
            if rng.random() < 0.5:
                c1 = degrade_resolution(c1, f)
            else:
                c2 = degrade_resolution(c2, f)
        strong = p.synthetic
        c1a = photometric(c1, rng, strong)
        c2a = photometric(c2, rng, strong)
        # padding stays black
        return Sample(normalize(c1a), normalize(c2a), idx1.astype(np.int64), idx2.astype(np.int64),
                      p.source, p.name, G, c1a if self.keep_raw else None, c2a if self.keep_raw else None)


def fixed_val_set(sampler: PairSampler, n: int, seed: int = 42) -> List[Sample]:
    rng = np.random.default_rng(seed)
    return [sampler.sample(rng) for _ in range(n)]


def to_torch(s: Sample, device="cpu"):
    return (torch.from_numpy(s.img1)[None].to(device), torch.from_numpy(s.img2)[None].to(device),
            torch.from_numpy(s.idx1).to(device), torch.from_numpy(s.idx2).to(device))

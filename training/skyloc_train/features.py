"""Test-time keypoints + descriptors from the stride-4 dense map (spec §2.2-§2.5), in numpy/torch.

This is the reference for the Rust port: hard detection (channel max, 3x3 spatial max with
-inf padding, Hessian edge test r = 5), SIFT-like sub-pixel refinement (|delta| < 0.5), bilinear
descriptor sampling (floor/ceil corners inside the map), L2, p_pix = 4 p + 1.5.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from . import data as D
from .swin_unet import SwinUNet, SwinUNetConfig


def load_net(ckpt_path: str, img_size: int = 0) -> SwinUNet:
    ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
    cfg = SwinUNetConfig(**ck["cfg"])
    if img_size:
        assert not cfg.ape or img_size == cfg.img_size, "APE models run at their training size only"
        cfg.img_size = img_size
    net = SwinUNet(cfg)
    net.load_state_dict(ck["model"])
    return net.eval()


def hard_detect(Dm: torch.Tensor, edge_r: float = 5.0):
    """Dm: (C, h, w) ReLU'd map.  Returns (c, i, j) index tensors of detections (spec §2.2)."""
    C, h, w = Dm.shape
    cmax = Dm.max(0, keepdim=True)[0]
    is_cmax = Dm == cmax
    lmax = F.max_pool2d(F.pad(Dm[None], [1, 1, 1, 1], value=float("-inf")), 3, 1)[0]
    is_lmax = Dm == lmax
    P = F.pad(Dm[None], [1, 1, 1, 1], value=0.0)[0]
    c_ = P[:, 1:-1, 1:-1]
    dii = P[:, :-2, 1:-1] - 2 * c_ + P[:, 2:, 1:-1]
    djj = P[:, 1:-1, :-2] - 2 * c_ + P[:, 1:-1, 2:]
    dij = 0.25 * (P[:, :-2, :-2] - P[:, :-2, 2:] - P[:, 2:, :-2] + P[:, 2:, 2:])
    det = dii * djj - dij * dij
    tr = dii + djj
    thr = (edge_r + 1) ** 2 / edge_r
    edge_ok = (det > 0) & (tr * tr <= thr * det)
    det_mask = is_cmax & is_lmax & edge_ok
    c, i, j = torch.nonzero(det_mask, as_tuple=True)
    # refinement (spec §2.3)
    di = 0.5 * (P[:, 2:, 1:-1] - P[:, :-2, 1:-1])
    dj = 0.5 * (P[:, 1:-1, 2:] - P[:, 1:-1, :-2])
    dt = det[c, i, j]
    dI = -(djj[c, i, j] * di[c, i, j] - dij[c, i, j] * dj[c, i, j]) / dt
    dJ = -(-dij[c, i, j] * di[c, i, j] + dii[c, i, j] * dj[c, i, j]) / dt
    ok = (dI.abs() < 0.5) & (dJ.abs() < 0.5)
    return c[ok], i[ok].float() + dI[ok], j[ok].float() + dJ[ok], Dm[c[ok], i[ok], j[ok]]


def sample_desc(Fm: torch.Tensor, fi: torch.Tensor, fj: torch.Tensor):
    """Bilinear sampling with floor/ceil corners; drops points with a corner outside (spec §2.4)."""
    C, h, w = Fm.shape
    i0, j0 = torch.floor(fi).long(), torch.floor(fj).long()
    i1, j1 = torch.ceil(fi).long(), torch.ceil(fj).long()
    ok = (i0 >= 0) & (j0 >= 0) & (i1 <= h - 1) & (j1 <= w - 1)
    fi, fj, i0, j0, i1, j1 = fi[ok], fj[ok], i0[ok], j0[ok], i1[ok], j1[ok]
    di, dj = fi - i0.float(), fj - j0.float()
    d = (Fm[:, i0, j0] * (1 - di) * (1 - dj) + Fm[:, i0, j1] * (1 - di) * dj
         + Fm[:, i1, j0] * di * (1 - dj) + Fm[:, i1, j1] * di * dj)
    return F.normalize(d, dim=0, eps=1e-12).t(), ok


@torch.no_grad()
def extract(net: SwinUNet, img_rgb: np.ndarray, max_kp: int = 2000, desc: str = "raw",
            valid: np.ndarray | None = None):
    """img_rgb: HxWx3 uint8.  Resized to the net's S x S.  Returns keypoints (N, 2) in ORIGINAL
    image pixel coordinates (x, y; 0-based pixel centres), descriptors (N, D), scores (N,).
    valid: optional HxW mask (non-zero = usable); keypoints on a zero pixel are dropped before
    the top-max_kp cap (the runtime drops keypoints whose descriptors see a view's padding)."""
    import cv2
    S = net.cfg.img_size
    H, W = img_rgb.shape[:2]
    im = cv2.resize(img_rgb, (S, S), interpolation=cv2.INTER_LINEAR)
    x = torch.from_numpy(D.normalize(im))[None]
    Fm = net(x, train_stride8=False)[0]
    Dm = F.relu(Fm)
    c, fi, fj, sc = hard_detect(Dm)
    src = Fm if desc == "raw" else Dm
    d, ok = sample_desc(src, fi, fj)
    fi, fj, sc = fi[ok], fj[ok], sc[ok]
    # map cell -> S-pixel centre (p_pix = 4 p + 1.5) -> original pixel centre
    xo = (4 * fj + 1.5 + 0.5) * (W / S) - 0.5
    yo = (4 * fi + 1.5 + 0.5) * (H / S) - 0.5
    if valid is not None:
        c_ = torch.clamp(torch.round(xo).long(), 0, W - 1)
        r_ = torch.clamp(torch.round(yo).long(), 0, H - 1)
        keep = torch.from_numpy(valid[r_.numpy(), c_.numpy()] > 0)
        xo, yo, sc, d = xo[keep], yo[keep], sc[keep], d[keep]
    if max_kp and sc.numel() > max_kp:
        top = torch.argsort(sc, descending=True)[:max_kp]
        xo, yo, sc, d = xo[top], yo[top], sc[top], d[top]
    return np.stack([xo.numpy(), yo.numpy()], 1), d.numpy(), sc.numpy()

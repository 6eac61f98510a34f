"""CurriculumLoc / D2-Net training loss, spec §3.4 exactly.

For one pair: raw stride-8 maps F1, F2 (1, D, h, w); correspondences as flat cell indices
idx1 (cells of map 1) and idx2 (matched cells of map 2, nearest cell).

  pos(c)  = D(d1(c), d2(q(c)))                 D(a,b) = 2 - 2<a,b>  (unit vectors)
  neg2(c) = min_{y: ||y - q(c)||_inf > K} D(d1(c), d2(y))
  neg1(c) = min_{x: ||x - c||_inf  > K} D(d2(q(c)), d1(x))   (excluded cells get +10)
  L_M(c)  = max(0, margin + pos - min(neg1, neg2))
  L_pair  = sum_c s1(c) s2(q(c)) L_M(c) / sum_c s1(c) s2(q(c))

s1, s2: soft detection scores (spec §2.1) over the whole map.  Descriptors: the raw (un-ReLU'd)
map, L2-normalized (as the authors' training code).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from .swin_unet import soft_detection_score


def grid_cells(h: int, w: int, device=None):
    ii, jj = torch.meshgrid(torch.arange(h, device=device), torch.arange(w, device=device), indexing="ij")
    return torch.stack([ii.reshape(-1), jj.reshape(-1)], 1).float()  # (h*w, 2) (i, j)


def pair_loss(F1, F2, idx1, idx2, margin: float = 1.0, safe_radius: int = 4,
              return_stats: bool = False):
    _, D, h1, w1 = F1.shape
    _, _, h2, w2 = F2.shape
    d1 = F.normalize(F1[0].reshape(D, -1), dim=0)  # D, N1
    d2 = F.normalize(F2[0].reshape(D, -1), dim=0)
    s1 = soft_detection_score(F1)[0].reshape(-1)
    s2 = soft_detection_score(F2)[0].reshape(-1)
    a = d1[:, idx1]  # D, n
    b = d2[:, idx2]
    pos = 2.0 - 2.0 * (a * b).sum(0)
    g1 = grid_cells(h1, w1, F1.device)
    g2 = grid_cells(h2, w2, F1.device)
    c1 = g1[idx1]
    c2 = g2[idx2]
    # neg2: against all cells of map 2 outside the safe radius around q(c)
    dist2 = 2.0 - 2.0 * (a.t() @ d2)  # n, N2
    far2 = (torch.abs(c2[:, None, :] - g2[None, :, :]).max(-1)[0] > safe_radius)
    neg2 = (dist2 + 10.0 * (~far2).float()).min(1)[0]
    dist1 = 2.0 - 2.0 * (b.t() @ d1)  # n, N1
    far1 = (torch.abs(c1[:, None, :] - g1[None, :, :]).max(-1)[0] > safe_radius)
    neg1 = (dist1 + 10.0 * (~far1).float()).min(1)[0]
    neg = torch.minimum(neg1, neg2)
    lm = F.relu(margin + pos - neg)
    wgt = s1[idx1] * s2[idx2]
    loss = (wgt * lm).sum() / torch.clamp(wgt.sum(), min=1e-12)
    if not return_stats:
        return loss
    with torch.no_grad():
        # matching stats: NN of d1(c) among all of map 2 within 1 cell of q(c)
        nn2 = dist2.argmin(1)
        err = torch.abs(g2[nn2] - c2).max(-1)[0]
        nn1 = dist1.argmin(1)
        mutual = (nn1 == idx1) & (nn2 == idx2)
        stats = dict(
            pos=pos.mean().item(), neg=neg.mean().item(),
            acc1=(err <= 1).float().mean().item(),
            acc0=(err == 0).float().mean().item(),
            mutual_exact=mutual.float().mean().item(),
            hinge_active=(lm > 0).float().mean().item(),
            n_corr=int(idx1.numel()),
        )
    return loss, stats


def dense_info_nce(F1, F2, idx1, idx2, tau: float = 0.1):
    """Auxiliary warm-up objective (ours, not in the paper): symmetric InfoNCE over all cells of
    the other map, on the same L2-normalized raw descriptors.  Used only as a curriculum at the
    start of training (weight annealed to 0), to avoid the D2-Net from-scratch collapse
    (all descriptors equal, spec loss stuck at the margin = 1)."""
    D = F1.shape[1]
    d1 = F.normalize(F1[0].reshape(D, -1), dim=0)
    d2 = F.normalize(F2[0].reshape(D, -1), dim=0)
    a = d1[:, idx1]
    b = d2[:, idx2]
    l12 = F.cross_entropy((a.t() @ d2) / tau, idx2)
    l21 = F.cross_entropy((b.t() @ d1) / tau, idx1)
    return 0.5 * (l12 + l21)


def variance_cov_reg(F_, gamma: float = 1.0):
    """Anti-collapse regularizer (ours, VICReg-style; not in the paper): on the L2-normalized raw
    descriptors scaled by sqrt(D), hinge on the per-channel spatial std (target >= gamma) and
    penalize off-diagonal channel covariance.  Returns (var_term, cov_term)."""
    D = F_.shape[1]
    d = F.normalize(F_[0].reshape(D, -1), dim=0) * (D ** 0.5)  # D, N
    d = d - d.mean(1, keepdim=True)
    std = torch.sqrt(d.var(1) + 1e-4)
    var_t = F.relu(gamma - std).mean()
    cov = (d @ d.t()) / (d.shape[1] - 1)
    off = cov - torch.diag(torch.diag(cov))
    cov_t = (off ** 2).sum() / D
    return var_t, cov_t

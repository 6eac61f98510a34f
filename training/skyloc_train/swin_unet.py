"""Swin-Descriptors: the symmetric Swin-Transformer U-Net of CurriculumLoc (spec §1).

Export-friendly re-implementation:
  * cyclic shifts are slice+concat (no torch.roll) so tract can run the ONNX graph;
  * window partition / reverse are 6-D reshape+permute with static shapes;
  * the SW-MSA mask is computed in-graph from a tiny per-window region-label buffer
    (nW x M^2 floats) instead of a (nW, M^2, M^2) constant, which keeps the ONNX small
    (set ``compact_masks=False`` for the reference behaviour with the full constant).

Head (spec §1.3): FinalPatchExpand_X4 -> NCHW -> conv3x3/2 (C->D, no bias) -> conv3x3/2 (D->D,
no bias) = stride 4 (test). Training applies the second conv once more with the same weights
(stride 8).  No nonlinearity between the convs.

Soft detection score (spec §2.1) with the 0/0 guard (beta := 0 where all channels are 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, asdict
from typing import List, Optional

import torch
import torch.nn as nn
import torch.nn.functional as F


@dataclass
class SwinUNetConfig:
    img_size: int = 224
    patch_size: int = 4
    in_chans: int = 3
    embed_dim: int = 96
    depths: List[int] = field(default_factory=lambda: [2, 2, 2, 2])
    num_heads: List[int] = field(default_factory=lambda: [3, 6, 12, 24])
    window_size: int = 7
    mlp_ratio: float = 4.0
    qkv_bias: bool = True
    drop_path_rate: float = 0.1
    ape: bool = True
    patch_norm: bool = True
    desc_dim: int = 512  # "num_classes" in the authors' code
    compact_masks: bool = True

    def to_dict(self):
        return asdict(self)


def paper_config(**kw) -> SwinUNetConfig:
    """The paper's configuration (C=96, 512-D, APE on, 224 input): 30,270,756 parameters."""
    return SwinUNetConfig(**kw)


def shipped_config(**kw) -> SwinUNetConfig:
    """The small configuration shipped to the browser (see training/README.md for measurements)."""
    base = dict(embed_dim=32, depths=[2, 2, 2, 2], num_heads=[1, 2, 4, 8], window_size=7,
                desc_dim=128, ape=False, drop_path_rate=0.05, img_size=224)
    base.update(kw)
    return SwinUNetConfig(**base)


CONFIGS = {"paper": paper_config, "shipped": shipped_config}


# ----------------------------------------------------------------------------- helpers

def cyclic_shift(x: torch.Tensor, s: int) -> torch.Tensor:
    """Equivalent of torch.roll(x, shifts=(s, s), dims=(1, 2)) for x of shape (B, H, W, C),
    written as slice+concat.  s may be negative."""
    H, W = x.shape[1], x.shape[2]
    sh = s % H
    sw = s % W
    if sh:
        x = torch.cat([x[:, H - sh:], x[:, :H - sh]], dim=1)
    if sw:
        x = torch.cat([x[:, :, W - sw:], x[:, :, :W - sw]], dim=2)
    return x


def window_partition(x: torch.Tensor, M: int) -> torch.Tensor:
    B, H, W, C = x.shape
    x = x.reshape(B, H // M, M, W // M, M, C)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(-1, M * M, C)


def window_reverse(w: torch.Tensor, M: int, B: int, H: int, W: int) -> torch.Tensor:
    C = w.shape[-1]
    x = w.reshape(B, H // M, W // M, M, M, C)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(B, H, W, C)


class DropPath(nn.Module):
    def __init__(self, p: float = 0.0):
        super().__init__()
        self.p = p

    def forward(self, x):
        if self.p == 0.0 or not self.training:
            return x
        keep = 1.0 - self.p
        mask = x.new_empty((x.shape[0],) + (1,) * (x.ndim - 1)).bernoulli_(keep)
        return x * mask / keep


class Mlp(nn.Module):
    def __init__(self, dim, hidden):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


def relative_position_index(M: int) -> torch.Tensor:
    coords = torch.stack(torch.meshgrid(torch.arange(M), torch.arange(M), indexing="ij"))
    flat = coords.flatten(1)  # 2, M*M
    rel = flat[:, :, None] - flat[:, None, :]  # 2, N, N
    rel = rel.permute(1, 2, 0).contiguous()
    rel[:, :, 0] += M - 1
    rel[:, :, 1] += M - 1
    rel[:, :, 0] *= 2 * M - 1
    return rel.sum(-1)  # N, N


def shift_region_labels(H: int, W: int, M: int, s: int) -> torch.Tensor:
    """Per-window region labels (nW, M*M) of the shifted map (spec §1.4)."""
    img = torch.zeros(1, H, W, 1)
    cnt = 0
    for hs in (slice(0, -M), slice(-M, -s), slice(-s, None)):
        for ws in (slice(0, -M), slice(-M, -s), slice(-s, None)):
            img[:, hs, ws, :] = cnt
            cnt += 1
    return window_partition(img, M).squeeze(-1)  # nW, N


class WindowAttention(nn.Module):
    def __init__(self, dim, M, heads, qkv_bias=True):
        super().__init__()
        self.dim, self.M, self.heads = dim, M, heads
        hd = dim // heads
        self.scale = hd ** -0.5
        self.relative_position_bias_table = nn.Parameter(torch.zeros((2 * M - 1) ** 2, heads))
        self.register_buffer("relative_position_index", relative_position_index(M), persistent=False)
        self.qkv = nn.Linear(dim, dim * 3, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)
        nn.init.trunc_normal_(self.relative_position_bias_table, std=0.02)

    def forward(self, x, mask: Optional[torch.Tensor] = None):
        B_, N, C = x.shape
        h = self.heads
        qkv = self.qkv(x).reshape(B_, N, 3, h, C // h).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        q = q * self.scale
        attn = q @ k.transpose(-2, -1)
        bias = self.relative_position_bias_table[self.relative_position_index.reshape(-1)]
        bias = bias.reshape(N, N, h).permute(2, 0, 1)
        attn = attn + bias.unsqueeze(0)
        if mask is not None:
            nW = mask.shape[0]
            attn = attn.reshape(B_ // nW, nW, h, N, N) + mask.unsqueeze(1).unsqueeze(0)
            attn = attn.reshape(-1, h, N, N)
        attn = attn.softmax(dim=-1)
        x = (attn @ v).transpose(1, 2).reshape(B_, N, C)
        return self.proj(x)


class SwinBlock(nn.Module):
    def __init__(self, dim, res, heads, M=7, shift=0, mlp_ratio=4.0, qkv_bias=True, drop_path=0.0,
                 compact_masks=True):
        super().__init__()
        self.dim, self.res, self.heads = dim, res, heads
        if min(res) <= M:
            shift = 0
            M = min(res)
        self.M, self.shift = M, shift
        self.norm1 = nn.LayerNorm(dim)
        self.attn = WindowAttention(dim, M, heads, qkv_bias)
        self.drop_path = DropPath(drop_path)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.compact_masks = compact_masks
        if shift > 0:
            lab = shift_region_labels(res[0], res[1], M, shift)
            if compact_masks:
                self.register_buffer("region_labels", lab, persistent=False)
            else:
                m = lab.unsqueeze(1) - lab.unsqueeze(2)
                m = m.masked_fill(m != 0, -100.0).masked_fill(m == 0, 0.0)
                self.register_buffer("attn_mask", m, persistent=False)
        else:
            self.region_labels = None
            self.attn_mask = None

    def _mask(self):
        if self.shift == 0:
            return None
        if self.compact_masks:
            lab = self.region_labels
            d = lab.unsqueeze(1) - lab.unsqueeze(2)
            # -100 where labels differ, 0 where equal (labels are small integers stored as floats)
            return (d != 0).to(lab.dtype) * -100.0
        return self.attn_mask

    def forward(self, x):
        H, W = self.res
        B, L, C = x.shape
        shortcut = x
        x = self.norm1(x).reshape(B, H, W, C)
        if self.shift > 0:
            x = cyclic_shift(x, -self.shift)
        w = window_partition(x, self.M)
        w = self.attn(w, self._mask())
        x = window_reverse(w, self.M, B, H, W)
        if self.shift > 0:
            x = cyclic_shift(x, self.shift)
        x = shortcut + self.drop_path(x.reshape(B, H * W, C))
        x = x + self.drop_path(self.mlp(self.norm2(x)))
        return x


class PatchMerging(nn.Module):
    def __init__(self, res, dim):
        super().__init__()
        self.res = res
        self.norm = nn.LayerNorm(4 * dim)
        self.reduction = nn.Linear(4 * dim, 2 * dim, bias=False)

    def forward(self, x):
        H, W = self.res
        B, L, C = x.shape
        x = x.reshape(B, H, W, C)
        x0 = x[:, 0::2, 0::2]
        x1 = x[:, 1::2, 0::2]
        x2 = x[:, 0::2, 1::2]
        x3 = x[:, 1::2, 1::2]
        x = torch.cat([x0, x1, x2, x3], -1).reshape(B, -1, 4 * C)
        return self.reduction(self.norm(x))


class PatchExpand(nn.Module):
    """x2 expand: Linear C->2C, (p1 p2 c) -> pixel (2h+p1, 2w+p2), LayerNorm(C/2)."""

    def __init__(self, res, dim, scale=2, out_per_pixel=None):
        super().__init__()
        self.res, self.dim, self.p = res, dim, scale
        self.c_out = out_per_pixel if out_per_pixel is not None else dim // scale
        self.expand = nn.Linear(dim, self.p * self.p * self.c_out, bias=False)
        self.norm = nn.LayerNorm(self.c_out)

    def forward(self, x):
        H, W = self.res
        B, L, C = x.shape
        p, c = self.p, self.c_out
        x = self.expand(x).reshape(B, H, W, p, p, c)
        x = x.permute(0, 1, 3, 2, 4, 5).reshape(B, H * p * W * p, c)
        return self.norm(x)


class BasicLayer(nn.Module):
    def __init__(self, dim, res, depth, heads, M, mlp_ratio, qkv_bias, dpr, downsample=False,
                 upsample=False, compact_masks=True):
        super().__init__()
        self.blocks = nn.ModuleList([
            SwinBlock(dim, res, heads, M, 0 if i % 2 == 0 else M // 2, mlp_ratio, qkv_bias, dpr[i],
                      compact_masks)
            for i in range(depth)])
        self.downsample = PatchMerging(res, dim) if downsample else None
        self.upsample = PatchExpand(res, dim, 2) if upsample else None

    def forward(self, x):
        for b in self.blocks:
            x = b(x)
        if self.downsample is not None:
            x = self.downsample(x)
        if self.upsample is not None:
            x = self.upsample(x)
        return x


class SwinUNet(nn.Module):
    """Dense descriptor network.  forward(x, train_stride8=False) -> raw map (B, D, H/4, W/4)
    or (B, D, H/8, W/8) with the stride-2 conv applied a second time (training)."""

    def __init__(self, cfg: SwinUNetConfig):
        super().__init__()
        self.cfg = cfg
        C, depths, heads, M = cfg.embed_dim, cfg.depths, cfg.num_heads, cfg.window_size
        n = len(depths)
        assert cfg.img_size % cfg.patch_size == 0
        r0 = cfg.img_size // cfg.patch_size
        assert r0 % (2 ** (n - 1)) == 0
        self.r0 = r0
        self.patch_embed = nn.Conv2d(cfg.in_chans, C, cfg.patch_size, cfg.patch_size)
        self.patch_norm = nn.LayerNorm(C) if cfg.patch_norm else nn.Identity()
        if cfg.ape:
            self.absolute_pos_embed = nn.Parameter(torch.zeros(1, r0 * r0, C))
            nn.init.trunc_normal_(self.absolute_pos_embed, std=0.02)
        else:
            self.absolute_pos_embed = None
        dpr = [v.item() for v in torch.linspace(0, cfg.drop_path_rate, sum(depths))]
        self.layers = nn.ModuleList()
        for i in range(n):
            r = r0 // (2 ** i)
            self.layers.append(BasicLayer(
                C * 2 ** i, (r, r), depths[i], heads[i], M, cfg.mlp_ratio, cfg.qkv_bias,
                dpr[sum(depths[:i]):sum(depths[:i + 1])], downsample=(i < n - 1),
                compact_masks=cfg.compact_masks))
        self.norm = nn.LayerNorm(C * 2 ** (n - 1))
        self.layers_up = nn.ModuleList()
        self.concat_back_dim = nn.ModuleList()
        for i in range(n):
            j = n - 1 - i
            dim = C * 2 ** j
            r = r0 // (2 ** j)
            self.concat_back_dim.append(nn.Linear(2 * dim, dim) if i > 0 else nn.Identity())
            if i == 0:
                self.layers_up.append(PatchExpand((r, r), dim, 2))
            else:
                self.layers_up.append(BasicLayer(
                    dim, (r, r), depths[j], heads[j], M, cfg.mlp_ratio, cfg.qkv_bias,
                    dpr[sum(depths[:j]):sum(depths[:j + 1])], upsample=(i < n - 1),
                    compact_masks=cfg.compact_masks))
        self.norm_up = nn.LayerNorm(C)
        self.up = PatchExpand((r0, r0), C, cfg.patch_size, out_per_pixel=C)
        self.output = nn.Conv2d(C, cfg.desc_dim, 3, 2, 1, bias=False)
        self.output_2 = nn.Conv2d(cfg.desc_dim, cfg.desc_dim, 3, 2, 1, bias=False)
        self.apply(self._init)

    @staticmethod
    def _init(m):
        if isinstance(m, nn.Linear):
            nn.init.trunc_normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)

    def encode(self, x):
        """Returns (bottleneck tokens, skip list)."""
        x = self.patch_embed(x).flatten(2).transpose(1, 2)
        x = self.patch_norm(x)
        if self.absolute_pos_embed is not None:
            x = x + self.absolute_pos_embed
        skips = []
        for layer in self.layers:
            skips.append(x)
            x = layer(x)
        return self.norm(x), skips

    def decode(self, x, skips, return_mid=False):
        n = len(self.layers)
        mids = []
        for i, layer in enumerate(self.layers_up):
            if i > 0:
                x = torch.cat([x, skips[n - 1 - i]], -1)
                x = self.concat_back_dim[i](x)
            x = layer(x)
            mids.append(x)
        x = self.norm_up(x)
        if return_mid:
            return x, mids
        return x

    def head(self, x, train_stride8=False):
        B = x.shape[0]
        r = self.r0
        x = self.up(x)  # B, (4r)^2, C
        s = r * self.cfg.patch_size
        x = x.reshape(B, s, s, -1).permute(0, 3, 1, 2)
        x = self.output(x)
        x = self.output_2(x)
        if train_stride8:
            x = self.output_2(x)
        return x

    def forward(self, x, train_stride8: bool = False, return_tokens: bool = False):
        z, skips = self.encode(x)
        d, mids = self.decode(z, skips, return_mid=True)
        out = self.head(d, train_stride8)
        if return_tokens:
            return out, z, mids
        return out


def count_params(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


# ----------------------------------------------------------------------------- soft detection

def soft_detection_score(F_: torch.Tensor, eps: float = 0.0) -> torch.Tensor:
    """Spec §2.1 (D2-Net soft detection), per image.  F_: (B, C, h, w) raw map.
    Returns s: (B, h, w), each image normalized to sum 1.  beta's 0/0 is defined as 0."""
    A = F.relu(F_)
    B = A.shape[0]
    m = A.reshape(B, -1).max(dim=1)[0].reshape(B, 1, 1, 1)
    m = torch.where(m > 0, m, torch.ones_like(m))
    E = torch.exp(A / m)
    # out-of-image neighbours count as exp(0) = 1
    S = F.avg_pool2d(F.pad(E, [1, 1, 1, 1], mode="constant", value=1.0), 3, stride=1) * 9.0
    alpha = E / S
    cmax = A.max(dim=1, keepdim=True)[0]
    beta = torch.where(cmax > 0, A / torch.where(cmax > 0, cmax, torch.ones_like(cmax)),
                       torch.zeros_like(A))
    gamma = (alpha * beta).max(dim=1)[0]
    tot = gamma.reshape(B, -1).sum(dim=1).reshape(B, 1, 1)
    return gamma / torch.clamp(tot, min=1e-12)


# ----------------------------------------------------------------------------- global head

class NetVLAD(nn.Module):
    """NetVLAD (spec §4): per-location L2, soft assignment 1x1 conv (no bias), K clusters,
    residual sums, intra-normalization, flatten, L2; then learned PCA-whitening linear
    projection (with bias) to out_dim and L2."""

    def __init__(self, dim, K=16, out_dim=256):
        super().__init__()
        self.K, self.dim, self.out_dim = K, dim, out_dim
        self.conv = nn.Conv2d(dim, K, 1, bias=False)
        self.centroids = nn.Parameter(torch.rand(K, dim))
        self.wpca = nn.Linear(K * dim, out_dim)

    def init_from_features(self, feats: torch.Tensor, alpha: float = 10.0):
        """feats: (N, dim) L2-normalized local features; k-means++-free init from random samples."""
        idx = torch.randperm(feats.shape[0])[: self.K]
        c = F.normalize(feats[idx], dim=1)
        with torch.no_grad():
            self.centroids.copy_(c)
            self.conv.weight.copy_((2 * alpha * c).unsqueeze(-1).unsqueeze(-1))

    def vlad(self, x):
        B, C, H, W = x.shape
        x = F.normalize(x, p=2, dim=1)
        a = F.softmax(self.conv(x).reshape(B, self.K, -1), dim=1)  # B,K,N
        xf = x.reshape(B, C, -1)  # B,C,N
        v = torch.bmm(a, xf.transpose(1, 2)) - a.sum(-1, keepdim=True) * self.centroids.unsqueeze(0)
        v = F.normalize(v, p=2, dim=2)
        return F.normalize(v.reshape(B, -1), p=2, dim=1)

    def forward(self, x):
        return F.normalize(self.wpca(self.vlad(x)), p=2, dim=1)


class SkylocNet(nn.Module):
    """Swin-Descriptors + NetVLAD on a decoder level (one pass gives local + global)."""

    def __init__(self, cfg: SwinUNetConfig, vlad_level: int = 1, vlad_K: int = 16, vlad_dim: int = 256):
        super().__init__()
        self.swin = SwinUNet(cfg)
        self.vlad_level = vlad_level  # index into decoder mids: 0 -> (r0/2^(n-2)) ... see dims below
        n = len(cfg.depths)
        # mids[i] is the output of layers_up[i]: i=0 -> res r0/2^(n-2), dim C*2^(n-2)
        j = n - 2 - vlad_level
        self.vlad_dim_in = cfg.embed_dim * 2 ** j if j >= 0 else cfg.embed_dim
        self.vlad_res = self.swin.r0 // 2 ** max(j, 0)
        self.netvlad = NetVLAD(self.vlad_dim_in, vlad_K, vlad_dim)

    def global_from_mids(self, mids):
        t = mids[self.vlad_level]
        B, L, C = t.shape
        r = int(round(math.sqrt(L)))
        return self.netvlad(t.transpose(1, 2).reshape(B, C, r, r))

    def forward(self, x, train_stride8: bool = False):
        out, z, mids = self.swin(x, train_stride8, return_tokens=True)
        return out, self.global_from_mids(mids)

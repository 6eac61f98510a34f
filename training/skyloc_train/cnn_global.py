"""A small VGG-style CNN + NetVLAD: the paper's separate global-descriptor network (VGG-16 +
NetVLAD, spec §4) scaled down for a web page and for CPU training.

Issue #3 leaves the global backbone open: the Swin encoder/decoder (one network pass gives the
local map and the global descriptor) or a separate small CNN, "decided by measured retrieval
quality". This is the CNN side of that comparison (`train_global.py --backbone cnn`).

Layout (input 224², output 14×14×128 like VGG-16's conv5 grid at 224²): a stride-2 stem conv,
then conv stages at 112 / 56 / 28 / 14 with 2×2 max pooling between them, BatchNorm + ReLU after
every conv except the last (NetVLAD normalizes each location itself; the NetVLAD paper also cuts
VGG at conv5_3 before its ReLU). 429,968 parameters (the NetVLAD + PCA-whitening head adds
1,057,024), ≈ 0.44 GMAC at 224².
"""
from __future__ import annotations

import torch
import torch.nn as nn

from .swin_unet import NetVLAD

CNN_WIDTHS = (16, 32, 64, 128, 128)


def _conv(cin, cout, stride=1, act=True):
    layers = [nn.Conv2d(cin, cout, 3, stride, 1, bias=not act)]
    if act:
        layers += [nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
    return layers


class SmallVGG(nn.Module):
    """224² RGB (normalized as the Swin model's input) → (B, 128, 14, 14) local features."""

    def __init__(self, widths=CNN_WIDTHS):
        super().__init__()
        w0, w1, w2, w3, w4 = widths
        self.out_dim = w4
        self.body = nn.Sequential(
            *_conv(3, w0, stride=2),                        # 112
            *_conv(w0, w1), nn.MaxPool2d(2),                # 56
            *_conv(w1, w2), *_conv(w2, w2), nn.MaxPool2d(2),  # 28
            *_conv(w2, w3), *_conv(w3, w3), nn.MaxPool2d(2),  # 14
            *_conv(w3, w4, act=False),
        )

    def forward(self, x):
        return self.body(x)


class CNNGlobal(nn.Module):
    """SmallVGG + NetVLAD (K clusters) + PCA-whitening to `dim`, L2-normalized output."""

    def __init__(self, K=32, dim=256, widths=CNN_WIDTHS):
        super().__init__()
        self.backbone = SmallVGG(widths)
        self.head = NetVLAD(self.backbone.out_dim, K, dim)

    def forward(self, x):
        return self.head(self.backbone(x))


def load_cnn_global(ck) -> CNNGlobal:
    """The CNNGlobal of a `train_global.py --backbone cnn` checkpoint (a path or a loaded dict), in eval mode."""
    if isinstance(ck, str):
        ck = torch.load(ck, map_location="cpu", weights_only=False)
    m = CNNGlobal(ck["K"], ck["dim"])
    m.backbone.load_state_dict(ck["cnn"])
    m.head.load_state_dict(ck["head"])
    return m.eval()

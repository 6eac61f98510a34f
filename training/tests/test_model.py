#!/usr/bin/env python3
"""Unit checks for the training code (run: python training/tests/test_model.py; also works with pytest)."""
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from skyloc_train.swin_unet import (SwinUNet, paper_config, shipped_config, count_params, cyclic_shift,  # noqa: E402
                                    soft_detection_score, NetVLAD)
from skyloc_train.loss import pair_loss  # noqa: E402

torch.set_num_threads(int(os.environ.get("SKYLOC_TRAIN_THREADS", "1")))


def test_paper_param_count():
    assert count_params(SwinUNet(paper_config())) == 30_270_756
    assert count_params(SwinUNet(paper_config(ape=False))) == 29_969_700


def test_cyclic_shift_is_roll():
    x = torch.randn(2, 14, 14, 5)
    for s in (3, -3, 1):
        assert torch.equal(cyclic_shift(x, s), torch.roll(x, shifts=(s, s), dims=(1, 2)))


def test_shapes_and_compact_masks():
    torch.manual_seed(0)
    a = SwinUNet(shipped_config()).eval()
    b = SwinUNet(shipped_config(compact_masks=False)).eval()
    b.load_state_dict(a.state_dict())
    x = torch.randn(1, 3, 224, 224)
    with torch.no_grad():
        ya, yb = a(x), b(x)
        y8 = a(x, train_stride8=True)
    assert ya.shape == (1, 128, 56, 56) and y8.shape == (1, 128, 28, 28)
    assert torch.allclose(ya, yb, atol=1e-5)


def test_soft_detection_guard():
    F_ = torch.zeros(1, 8, 6, 6)
    F_[0, 2, 3, 3] = 1.0
    s = soft_detection_score(F_)
    assert torch.isfinite(s).all() and abs(s.sum().item() - 1) < 1e-5
    s0 = soft_detection_score(torch.zeros(1, 4, 5, 5))
    assert torch.isfinite(s0).all()


def test_loss_identical_maps_below_margin():
    torch.manual_seed(0)
    F1 = torch.randn(1, 32, 28, 28)
    idx = torch.arange(28 * 28)
    l = pair_loss(F1, F1.clone(), idx, idx)
    assert l.item() < 1.0  # pos = 0, random negatives are far


def test_netvlad_shape():
    h = NetVLAD(64, 8, 32)
    g = h(torch.randn(2, 64, 7, 7))
    assert g.shape == (2, 32) and torch.allclose(g.norm(dim=1), torch.ones(2), atol=1e-5)


def test_cnn_global_shape_and_grid():
    from skyloc_train.cnn_global import CNNGlobal
    m = CNNGlobal(32, 256).eval()
    x = torch.randn(2, 3, 224, 224)
    assert m.backbone(x).shape == (2, 128, 14, 14)  # VGG-16 conv5's grid at 224
    g = m(x)
    assert g.shape == (2, 256) and torch.allclose(g.norm(dim=1), torch.ones(2), atol=1e-5)
    assert count_params(m.backbone) < 500_000


if __name__ == "__main__":
    for k, v in list(globals().items()):
        if k.startswith("test_"):
            v()
            print("ok", k)

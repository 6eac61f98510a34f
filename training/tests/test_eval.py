#!/usr/bin/env python3
"""Unit checks for the evaluation helpers and the pair sampler's shift (run: python
training/tests/test_eval.py; also works with pytest)."""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import eval_pairs as E  # noqa: E402
import eval_position_bias as P  # noqa: E402
from skyloc_train.data import degrade_resolution, draw_shift  # noqa: E402


def similarity(deg, s, tx, ty):
    c, n = s * np.cos(np.radians(deg)), s * np.sin(np.radians(deg))
    return np.array([[c, -n, tx], [n, c, ty], [0, 0, 1.0]])


def test_every_estimator_recovers_a_similarity_among_outliers():
    rng = np.random.default_rng(0)
    H = similarity(17, 0.8, 30, -12)
    a = rng.uniform(0, 192, (80, 2))
    b = E.apply_h(H, a)
    b[:30] = rng.uniform(0, 192, (30, 2))  # 37.5 % outliers
    corners = np.array([[0, 0], [191, 0], [191, 191], [0, 191]], float)
    for est in ("homography", "affine", "similarity"):
        Hest, inl = E.estimate(a, b, est, 2000)
        assert Hest is not None, est
        err = np.linalg.norm(E.apply_h(Hest, corners) - E.apply_h(H, corners), axis=1).max()
        assert err < 0.05, (est, err)
        assert int(inl.sum()) == 50, (est, int(inl.sum()))


def test_score_counts_correct_matches_and_success():
    H = similarity(5, 1.0, 10, 20)
    a = np.array([[x, y] for x in range(20, 180, 20) for y in range(20, 180, 20)], float)
    b = E.apply_h(H, a)
    b[::4] += 7.0  # every fourth is 9.9 px off: not correct (3 px), a RANSAC outlier (5 px)
    r = E.score(a, b, H, 192, 192, "similarity")
    assert r["matches"] == len(a) and r["correct"] == len(a) - len(a[::4])
    assert r["success"] and r["inliers"] == r["correct"]


def test_position_counts_right_and_identity():
    dx, dy = 64, 48
    pb = np.array([[10.0, 10.0], [50.0, 60.0], [100.0, 100.0]])
    pa = np.array([[10.0 + dx, 10.0 + dy], [51.0, 60.0], [0.0, 0.0]])  # right, identity, neither
    assert P.counts(pa, pb, dx, dy) == (3, 1, 1)
    assert P.counts(np.zeros((0, 2)), np.zeros((0, 2)), dx, dy) == (0, 0, 0)


def test_draw_shift_respects_the_minimum_and_replays_without_it():
    rng = np.random.default_rng(1)
    sh = np.array([draw_shift(rng, 72, 40) for _ in range(2000)])
    assert np.abs(sh).max(1).min() >= 40 and np.abs(sh).max() <= 72
    r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
    assert np.array_equal(draw_shift(r1, 72), r2.uniform(-72, 72, 2))


def test_degrade_resolution_keeps_the_geometry_and_removes_detail_finer_than_the_factor():
    rng = np.random.default_rng(5)
    flat = np.full((224, 224, 3), 117, np.uint8)
    assert np.array_equal(degrade_resolution(flat, 2.8), flat)
    yy, xx = np.mgrid[0:224, 0:224]
    fine = np.repeat((((xx + yy) % 2) * 255).astype(np.uint8)[..., None], 3, -1)   # 1 px checkerboard
    out = degrade_resolution(fine, 2.0)
    assert out.shape == fine.shape and out.dtype == np.uint8
    assert out.std() < 0.05 * fine.std()
    coarse = np.repeat((((xx // 32 + yy // 32) % 2) * 255).astype(np.uint8)[..., None], 3, -1)
    out = degrade_resolution(coarse, 3.0)
    inner = (xx % 32 > 4) & (xx % 32 < 27) & (yy % 32 > 4) & (yy % 32 < 27)
    assert np.abs(out[inner].astype(int) - coarse[inner].astype(int)).max() <= 1   # 32 px squares survive
    noise = rng.integers(0, 256, (100, 60, 3), dtype=np.uint8)
    assert degrade_resolution(noise, 3.5).shape == noise.shape


if __name__ == "__main__":
    for name, fn in list(globals().items()):
        if name.startswith("test_"):
            fn()
            print("ok", name)

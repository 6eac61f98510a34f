"""Oracle tests for skyloc's network-input preprocessing (src/features/inference.rs).

The contract (module docs of src/features/inference.rs): per axis a box factor
k = ceil(W0 / 2W) if W0 > 2W else 1; crop to k * (W0 // k); average k x k
blocks; bilinear resize with half-pixel centres (align_corners=False, no
antialias, edge clamping); x = (v / 255 - mean) / std, RGB, CHW.

Oracles:

* ``reference_preprocess`` below: a NumPy float64 implementation of that
  contract, meant to be copied by training/export code;
* OpenCV: ``cv2.resize(INTER_AREA)`` to the intermediate size (exact block
  means for integer factors), then ``cv2.resize(INTER_LINEAR)`` on float32
  data — an independent implementation of the same resampling.

Inputs are seeded random images of awkward sizes (up- and downscaling,
non-uniform aspect, remainders) and one real drone photo.
"""
import os

import cv2
import numpy as np
import pytest

MEAN = np.array([0.559, 0.573, 0.555])
STD = np.array([0.185, 0.172, 0.176])
TOL = 1e-4  # normalized units (about 0.005 grey levels)


def box_factor(n_in, n_out):
    return -(-n_in // (2 * n_out)) if n_in > 2 * n_out else 1


def bilinear_taps(n_in, n_out):
    """PyTorch ``interpolate(mode='bilinear', align_corners=False)`` along one axis."""
    u = np.maximum((np.arange(n_out) + 0.5) * n_in / n_out - 0.5, 0.0)
    i0 = np.minimum(np.floor(u).astype(np.int64), n_in - 1)
    i1 = np.minimum(i0 + 1, n_in - 1)
    lam = np.where(i1 == i0, 0.0, u - i0)
    return i0, i1, lam


def reference_preprocess(rgb_u8, out_w, out_h, mean=MEAN, std=STD):
    """HWC uint8 RGB -> CHW float normalized network input (skyloc's contract)."""
    h0, w0 = rgb_u8.shape[:2]
    kx, ky = box_factor(w0, out_w), box_factor(h0, out_h)
    w1, h1 = w0 // kx, h0 // ky
    x = rgb_u8[: h1 * ky, : w1 * kx].astype(np.float64)
    x = x.reshape(h1, ky, w1, kx, 3).mean(axis=(1, 3))
    i0, i1, lam = bilinear_taps(w1, out_w)
    x = x[:, i0] * (1 - lam)[None, :, None] + x[:, i1] * lam[None, :, None]
    i0, i1, lam = bilinear_taps(h1, out_h)
    x = x[i0] * (1 - lam)[:, None, None] + x[i1] * lam[:, None, None]
    x = (x / 255.0 - mean) / std
    return x.transpose(2, 0, 1)


def opencv_preprocess(rgb_u8, out_w, out_h, mean=MEAN, std=STD):
    h0, w0 = rgb_u8.shape[:2]
    kx, ky = box_factor(w0, out_w), box_factor(h0, out_h)
    w1, h1 = w0 // kx, h0 // ky
    x = np.ascontiguousarray(rgb_u8[: h1 * ky, : w1 * kx]).astype(np.float32)
    if (kx, ky) != (1, 1):
        x = cv2.resize(x, (w1, h1), interpolation=cv2.INTER_AREA)
    x = cv2.resize(x, (out_w, out_h), interpolation=cv2.INTER_LINEAR).astype(np.float64)
    x = (x / 255.0 - mean) / std
    return x.transpose(2, 0, 1)


def run_preprocess(run_oracle, tmp_path, rgb, out_w, out_h):
    path = tmp_path / "image.rgb"
    np.ascontiguousarray(rgb, dtype=np.uint8).tofile(path)
    h0, w0 = rgb.shape[:2]
    res = run_oracle("oracle_inference", {
        "rgb_path": str(path), "width": w0, "height": h0, "out_width": out_w, "out_height": out_h,
    })
    assert "error" not in res, res
    assert res["box_factor"] == [box_factor(w0, out_w), box_factor(h0, out_h)]
    return np.array(res["data"], np.float64).reshape(3, out_h, out_w)


SIZES = [
    (37, 23, 16, 12),
    (7, 5, 3, 2),
    (50, 40, 224, 224),      # upscaling
    (300, 200, 224, 224),    # mild shrink in x, upscaling in y
    (449, 1001, 224, 224),   # box 2 x 3 with remainders
    (1000, 750, 224, 224),   # box 3 x 2
    (4000, 3000, 224, 224),  # a drone photo's size: box 9 x 7
]


@pytest.mark.parametrize("w0,h0,out_w,out_h", SIZES)
def test_preprocess_matches_reference_and_opencv(run_oracle, tmp_path, w0, h0, out_w, out_h):
    rng = np.random.default_rng(w0 * 7919 + h0)
    rgb = rng.integers(0, 256, size=(h0, w0, 3), dtype=np.uint8)
    got = run_preprocess(run_oracle, tmp_path, rgb, out_w, out_h)
    d_ref = np.abs(got - reference_preprocess(rgb, out_w, out_h)).max()
    d_cv = np.abs(got - opencv_preprocess(rgb, out_w, out_h)).max()
    print(f"{w0}x{h0} -> {out_w}x{out_h}: max |rust - numpy| = {d_ref:.2e}, max |rust - opencv| = {d_cv:.2e}")
    assert d_ref < TOL and d_cv < TOL


def test_preprocess_real_drone_photo(run_oracle, tmp_path, data_dir):
    path = data_dir / "brighton-beach" / "images" / "DJI_0018.JPG"
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert bgr is not None, path
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    got = run_preprocess(run_oracle, tmp_path, rgb, 224, 224)
    d_ref = np.abs(got - reference_preprocess(rgb, 224, 224)).max()
    d_cv = np.abs(got - opencv_preprocess(rgb, 224, 224)).max()
    # Plain bilinear without the box step (what cv2.resize(INTER_LINEAR) alone does) differs a lot:
    plain = cv2.resize(rgb.astype(np.float32), (224, 224), interpolation=cv2.INTER_LINEAR).astype(np.float64)
    plain = ((plain / 255.0 - MEAN) / STD).transpose(2, 0, 1)
    d_plain = np.abs(got - plain).max()
    print(f"{rgb.shape[1]}x{rgb.shape[0]} photo -> 224x224: max |rust - numpy| = {d_ref:.2e}, "
          f"max |rust - opencv| = {d_cv:.2e}; vs plain bilinear (aliased) {d_plain:.2f}")
    assert d_ref < TOL and d_cv < TOL

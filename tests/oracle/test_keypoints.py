"""Oracle tests for skyloc's keypoint detection (src/features/keypoints.rs, spec §2.1–§2.5).

The oracle is a straightforward vectorized numpy port of the reference
(D2-Net / CurriculumLoc) hard detection, written like the PyTorch code:
whole-map channel max, 3×3 max-pool with −∞ padding, finite-difference
"convolutions" with zero padding, the Hessian edge test, the Newton step,
floor/ceil bilinear sampling and ``F.normalize``. Two documented skyloc
choices are applied on top: one keypoint per cell (the lowest detecting
channel), and positions mapped to original pixels with the half-pixel
convention ``x_orig = (x_in + 0.5)·W/w − 0.5``. Scores are the map value at
the detection cell; order is descending score, then row-major cell.

Both sides compute the derivatives in float64 with the same expressions, so
the detected sets must be identical; positions agree to 1e-9 px and the
float32 descriptors to 1e-6. The soft detection score is D2-Net's
``SoftDetectionModule`` in float64 with the 0/0 guards of the spec.
"""
import numpy as np
import pytest

EDGE_RATIO = 5.0


def shifts(padded, h, w):
    """The 3×3 shifted views of a (C, h+2, w+2) padded array, keyed by (di, dj)."""
    return {
        (di, dj): padded[:, 1 + di : 1 + di + h, 1 + dj : 1 + dj + w]
        for di in (-1, 0, 1)
        for dj in (-1, 0, 1)
    }


def numpy_detect(D, max_keypoints=0, edge_ratio=EDGE_RATIO, stride=4.0, offset=1.5, input_size=None, original_size=None):
    D = np.asarray(D, np.float32)
    C, h, w = D.shape
    Dd = D.astype(np.float64)
    is_cmax = D == D.max(axis=0, keepdims=True)
    ninf = shifts(np.pad(D, ((0, 0), (1, 1), (1, 1)), constant_values=-np.inf), h, w)
    is_local = D == np.max(np.stack(list(ninf.values())), axis=0)
    s = shifts(np.pad(Dd, ((0, 0), (1, 1), (1, 1))), h, w)
    dii = s[-1, 0] - 2.0 * s[0, 0] + s[1, 0]
    djj = s[0, -1] - 2.0 * s[0, 0] + s[0, 1]
    dij = 0.25 * (s[-1, -1] - s[-1, 1] - s[1, -1] + s[1, 1])
    di = 0.5 * (s[1, 0] - s[-1, 0])
    dj = 0.5 * (s[0, 1] - s[0, -1])
    det = dii * djj - dij * dij
    tr = dii + djj
    thr = (edge_ratio + 1.0) * (edge_ratio + 1.0) / edge_ratio
    with np.errstate(divide="ignore", invalid="ignore"):
        not_edge = (det > 0) & (tr * tr / det <= thr)
        step_i = -(djj * di - dij * dj) / det
        step_j = -(-dij * di + dii * dj) / det
    detected = is_cmax & is_local & not_edge
    fired = detected.any(axis=0)
    channel = detected.argmax(axis=0)  # lowest detecting channel

    found = []
    for i, j in zip(*np.nonzero(fired)):
        c = channel[i, j]
        si, sj = step_i[c, i, j], step_j[c, i, j]
        if not (abs(si) < 0.5 and abs(sj) < 0.5):
            continue
        y, x = i + si, j + sj
        i0, i1, j0, j1 = np.floor(y), np.ceil(y), np.floor(x), np.ceil(x)
        if not (i0 >= 0 and j0 >= 0 and i1 <= h - 1 and j1 <= w - 1):
            continue
        found.append((-float(D[c, i, j]), i * w + j, x, y, int(i0), int(i1), int(j0), int(j1)))
    found.sort(key=lambda t: (t[0], t[1]))
    if max_keypoints > 0:
        found = found[:max_keypoints]

    input_size = input_size or (4 * w, 4 * h)
    original_size = original_size or input_size
    sx = original_size[0] / input_size[0]
    sy = original_size[1] / input_size[1]
    positions, scores, descriptors = [], [], []
    for neg, _, x, y, i0, i1, j0, j1 in found:
        fy, fx = y - i0, x - j0
        v = (
            (1 - fy) * (1 - fx) * Dd[:, i0, j0]
            + (1 - fy) * fx * Dd[:, i0, j1]
            + fy * (1 - fx) * Dd[:, i1, j0]
            + fy * fx * Dd[:, i1, j1]
        )
        v = v / max(np.linalg.norm(v), 1e-12)
        xi, yi = stride * x + offset, stride * y + offset
        positions.append([(xi + 0.5) * sx - 0.5, (yi + 0.5) * sy - 0.5])
        scores.append(-neg)
        descriptors.append(v)
    return np.array(positions).reshape(-1, 2), np.array(scores), np.array(descriptors).reshape(-1, C)


def numpy_soft(F):
    A = np.maximum(np.asarray(F, np.float64), 0.0)
    C, h, w = A.shape
    m = A.max()
    E = np.exp(A / m) if m > 0 else np.ones_like(A)
    padded = np.pad(E, ((0, 0), (1, 1), (1, 1)), constant_values=1.0)
    S = sum(shifts(padded, h, w).values())
    alpha = E / S
    cmax = A.max(axis=0, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.where(cmax > 0, A / cmax, 0.0)
    gamma = (alpha * beta).max(axis=0)
    t = gamma.sum()
    return (gamma / t if t > 0 else np.full((h, w), 1.0 / (h * w))).ravel()


def payload(op, D, **kw):
    C, h, w = D.shape
    p = {"op": op, "data": [float(v) for v in np.asarray(D, np.float32).ravel()], "channels": C, "height": h, "width": w}
    p.update({k: (list(v) if isinstance(v, tuple) else v) for k, v in kw.items() if v is not None})
    return p


def blobs(rng, C, h, w, n):
    """Per channel, a sum of `n` random anisotropic Gaussians, ReLU'd noise added."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    D = np.zeros((C, h, w))
    for c in range(C):
        for _ in range(n):
            x0, y0 = rng.uniform(-1, w), rng.uniform(-1, h)
            sx, sy = rng.uniform(0.7, 3.0, 2)
            D[c] += rng.uniform(0.2, 1.0) * np.exp(-0.5 * (((xx - x0) / sx) ** 2 + ((yy - y0) / sy) ** 2))
    return np.maximum(D + 0.05 * rng.standard_normal(D.shape), 0.0).astype(np.float32)


CASES = {
    "relu_noise": lambda rng: np.maximum(rng.standard_normal((16, 24, 24)), 0).astype(np.float32),
    "blobs": lambda rng: blobs(rng, 8, 30, 40, 6),
    # Values on a coarse grid: many channel ties, plateaus and exact-threshold cases.
    "quantized": lambda rng: (np.round(np.maximum(rng.standard_normal((6, 20, 20)), 0) * 2) / 2).astype(np.float32),
    "spec_size": lambda rng: np.maximum(rng.standard_normal((64, 56, 56)) + 0.3 * blobs(rng, 1, 56, 56, 40), 0).astype(np.float32),
}


def compare(run_oracle, D, **kw):
    pos, sc, desc = numpy_detect(D, **kw)
    out = run_oracle("oracle_keypoints", payload("detect", D, **kw))
    assert "error" not in out, out
    got_pos = np.array(out["positions"], float).reshape(-1, 2)
    got_sc = np.array(out["scores"], float)
    got_desc = np.array(out["descriptors"], float).reshape(-1, D.shape[0])
    assert out["dim"] == D.shape[0]
    assert len(got_pos) == len(pos), (len(got_pos), len(pos))
    dp = float(np.max(np.abs(got_pos - pos), initial=0.0))
    ds = float(np.max(np.abs(got_sc.astype(np.float32) - sc.astype(np.float32)), initial=0.0))
    dd = float(np.max(np.abs(got_desc - desc), initial=0.0))
    return len(pos), dp, ds, dd


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_detect_matches_numpy(run_oracle, case, seed):
    rng = np.random.default_rng(1000 * seed + len(case))
    D = CASES[case](rng)
    for kw in (
        {},
        {"max_keypoints": 25},
        {"input_size": (224, 224), "original_size": (4000, 2250)},
        {"edge_ratio": 10.0, "stride": 8.0, "offset": 3.5},
    ):
        n, dp, ds, dd = compare(run_oracle, D, **kw)
        print(f"{case} seed {seed} {kw}: {n} keypoints, max |Δpos| {dp:.2e} px, |Δscore| {ds:.1e}, |Δdesc| {dd:.2e}")
        assert dp < 1e-9 and ds == 0.0 and dd < 1e-6
        if case != "quantized":
            assert n > 0


@pytest.mark.parametrize("seed", [0, 1])
def test_soft_detection_score_matches_numpy(run_oracle, seed):
    rng = np.random.default_rng(seed)
    F = rng.standard_normal((12, 17, 23)).astype(np.float32)
    out = run_oracle("oracle_keypoints", payload("soft", F))
    got = np.array(out["score"], float)
    want = numpy_soft(F)
    d = float(np.max(np.abs(got - want)))
    print(f"soft seed {seed}: sum {got.sum():.8f}, max |Δ| {d:.2e} (max value {want.max():.2e})")
    assert abs(got.sum() - 1.0) < 1e-5 and d < 1e-8


def test_bad_input_is_reported(run_oracle):
    out = run_oracle("oracle_keypoints", {"op": "detect", "data": [0.0] * 5, "channels": 1, "height": 2, "width": 3})
    assert out["kind"] == "bad_input", out
    D = np.ones((1, 2, 2), np.float32)
    out = run_oracle("oracle_keypoints", payload("detect", D, input_size=(0, 8)))
    assert out["kind"] == "bad_input", out

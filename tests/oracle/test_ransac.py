"""Oracle tests for skyloc's 2-D estimation (transform2d, ransac, matching).

Oracles, chosen so that their definition matches ours:

* affine LS fit: numpy ``lstsq`` on ``[x y 1]`` (exact LS, same definition);
  also OpenCV ``estimateAffine2D`` with an all-accepting RANSAC threshold and
  Levenberg-Marquardt refinement, whose optimum is the same LS solution.
* similarity LS fit: numpy ``lstsq`` on the linear 4-parameter system
  ``[a -b tx; b a ty]`` (= Umeyama with scale); also OpenCV
  ``estimateAffinePartial2D`` (LM-refined, same optimum).
* euclidean LS fit: numpy SVD Umeyama without scale (Kabsch, reflection
  corrected); OpenCV has no 2-D rigid estimator.
* projective fit: numpy Hartley-normalized DLT via SVD (our definition:
  algebraic error); also ``cv2.findHomography(method=0)``, which adds LM
  refinement of the geometric error, so it is compared with a looser tolerance.
* RANSAC: ``cv2.estimateAffine2D`` / ``estimateAffinePartial2D`` /
  ``findHomography`` with ``RANSAC`` and the same threshold. OpenCV returns the
  mask of its best *minimal-sample* hypothesis next to the LM-refined model,
  while we return the inliers of our final refit; so the labels compared are
  OpenCV's final model's inliers (residual < threshold), which must agree with
  ours on >= 98 % of the pairs (OpenCV's raw mask is printed, and must agree on
  >= 95 %); both transforms must be close to the truth.
* nearest neighbours: numpy brute force over the full similarity matrix.
"""
import cv2
import numpy as np
import pytest

CORNERS = np.array([[0, 0], [500, 0], [0, 500], [500, 500], [250, 250]], float)

TRUTH = {
    "euclidean": np.array([[np.cos(0.4), -np.sin(0.4), 60], [np.sin(0.4), np.cos(0.4), -35], [0, 0, 1]]),
    "similarity": np.array(
        [[0.8 * np.cos(0.4), -0.8 * np.sin(0.4), 60], [0.8 * np.sin(0.4), 0.8 * np.cos(0.4), -35], [0, 0, 1]]
    ),
    "affine": np.array([[0.9, 0.15, 25], [-0.2, 1.1, 40], [0, 0, 1]]),
    "projective": np.array([[0.95, 0.1, 20], [-0.05, 1.05, 10], [3e-4, -2e-4, 1]]),
}


def apply(m, pts):
    h = np.c_[pts, np.ones(len(pts))] @ np.asarray(m).T
    return h[:, :2] / h[:, 2:3]


def corner_err(a, b):
    return float(np.max(np.linalg.norm(apply(a, CORNERS) - apply(b, CORNERS), axis=1)))


def as3(m23):
    return np.vstack([m23, [0, 0, 1]])


def mat(out):
    return np.array(out["matrix"], float).reshape(3, 3)


def cloud(seed, n, model, noise, outliers=0.0):
    rng = np.random.default_rng(seed)
    src = rng.uniform(0, 500, (n, 2))
    dst = apply(TRUTH[model], src) + rng.normal(0, noise, (n, 2))
    is_out = rng.uniform(size=n) < outliers
    for i in np.flatnonzero(is_out):
        while True:
            o = rng.uniform(-50, 550, 2)
            if np.linalg.norm(o - apply(TRUTH[model], src[i : i + 1])[0]) > 60:
                dst[i] = o
                break
    return src, dst, ~is_out


def ours(run_oracle, op, model, src, dst, **kw):
    out = run_oracle("oracle_ransac", {"op": op, "model": model, "src": src.tolist(), "dst": dst.tolist(), **kw})
    assert "error" not in out, out
    return out


def np_affine(src, dst):
    a = np.c_[src, np.ones(len(src))]
    x, *_ = np.linalg.lstsq(a, dst, rcond=None)
    return as3(x.T)


def np_similarity(src, dst):
    n = len(src)
    a = np.zeros((2 * n, 4))
    a[0::2] = np.c_[src[:, 0], -src[:, 1], np.ones(n), np.zeros(n)]
    a[1::2] = np.c_[src[:, 1], src[:, 0], np.zeros(n), np.ones(n)]
    (p, q, tx, ty), *_ = np.linalg.lstsq(a, dst.reshape(-1), rcond=None)
    return np.array([[p, -q, tx], [q, p, ty], [0, 0, 1]])


def np_euclidean(src, dst):
    ms, md = src.mean(0), dst.mean(0)
    c = (dst - md).T @ (src - ms) / len(src)
    u, _, vt = np.linalg.svd(c)
    s = np.diag([1, np.sign(np.linalg.det(u) * np.linalg.det(vt))])
    r = u @ s @ vt
    return as3(np.c_[r, md - r @ ms])


def np_dlt(src, dst):
    def norm(p):
        m = p.mean(0)
        k = np.sqrt(2) / np.mean(np.linalg.norm(p - m, axis=1))
        return np.array([[k, 0, -k * m[0]], [0, k, -k * m[1]], [0, 0, 1]])

    ts, td = norm(src), norm(dst)
    s, d = apply(ts, src), apply(td, dst)
    rows = []
    for (x, y), (u, v) in zip(s, d):
        rows.append([-x, -y, -1, 0, 0, 0, u * x, u * y, u])
        rows.append([0, 0, 0, -x, -y, -1, v * x, v * y, v])
    _, _, vt = np.linalg.svd(np.array(rows))
    h = np.linalg.inv(td) @ vt[-1].reshape(3, 3) @ ts
    return h / h[2, 2]


LS_CASES = [
    # model, numpy oracle, tolerance vs numpy (px at the corners)
    ("affine", np_affine, 1e-7),
    ("similarity", np_similarity, 1e-7),
    ("euclidean", np_euclidean, 1e-7),
    ("projective", np_dlt, 1e-6),
]


@pytest.mark.parametrize("model,oracle,tol", LS_CASES)
def test_least_squares_fit_matches_numpy(run_oracle, model, oracle, tol):
    worst = 0.0
    for seed in range(5):
        src, dst, _ = cloud(seed, 200, model, noise=2.0)
        m = mat(ours(run_oracle, "fit", model, src, dst))
        e = corner_err(m, oracle(src, dst))
        worst = max(worst, e)
    print(f"\n[{model}] LS fit vs numpy: max corner difference {worst:.3e} px (tol {tol:g})")
    assert worst < tol


def test_least_squares_fit_matches_opencv(run_oracle):
    crit = dict(method=cv2.RANSAC, ransacReprojThreshold=1e5, maxIters=10, refineIters=200)
    worst = {"affine": 0.0, "similarity": 0.0, "projective": 0.0}
    for seed in range(5):
        src, dst, _ = cloud(seed, 200, "affine", noise=2.0)
        m_cv, _ = cv2.estimateAffine2D(src, dst, **crit)
        m = mat(ours(run_oracle, "fit", "affine", src, dst))
        worst["affine"] = max(worst["affine"], corner_err(m, as3(m_cv)))

        src, dst, _ = cloud(seed, 200, "similarity", noise=2.0)
        m_cv, _ = cv2.estimateAffinePartial2D(src, dst, **crit)
        m = mat(ours(run_oracle, "fit", "similarity", src, dst))
        worst["similarity"] = max(worst["similarity"], corner_err(m, as3(m_cv)))

        src, dst, _ = cloud(seed, 200, "projective", noise=0.5)
        h_cv, _ = cv2.findHomography(src, dst, 0)
        m = mat(ours(run_oracle, "fit", "projective", src, dst))
        worst["projective"] = max(worst["projective"], corner_err(m, h_cv))
    print(f"\nLS fit vs OpenCV (max corner difference, px): {worst}")
    assert worst["affine"] < 1e-3
    assert worst["similarity"] < 1e-3
    # findHomography(method=0) refines the geometric error (LM), we stop at the DLT.
    assert worst["projective"] < 0.1


def test_degenerate_fits_are_errors(run_oracle):
    src = np.array([[0, 0], [1, 1], [2, 2], [3, 3.0]])
    for model in ["affine", "projective"]:
        out = run_oracle("oracle_ransac", {"op": "fit", "model": model, "src": src.tolist(), "dst": src.tolist()})
        assert out.get("kind") == "bad_input", out
    out = run_oracle("oracle_ransac", {"op": "ransac", "model": "affine", "src": src.tolist(), "dst": src.tolist()})
    assert out == {"found": False}


def cv_ransac(model, src, dst, thr):
    kw = dict(method=cv2.RANSAC, ransacReprojThreshold=thr, maxIters=5000, confidence=0.999)
    if model == "affine":
        m, mask = cv2.estimateAffine2D(src, dst, refineIters=10, **kw)
        return as3(m), mask
    if model == "similarity":
        m, mask = cv2.estimateAffinePartial2D(src, dst, refineIters=10, **kw)
        return as3(m), mask
    h, mask = cv2.findHomography(src, dst, cv2.RANSAC, thr, maxIters=5000, confidence=0.999)
    return h, mask


@pytest.mark.parametrize("model", ["affine", "similarity", "projective", "euclidean"])
@pytest.mark.parametrize("outliers", [0.3, 0.5])
def test_ransac_agrees_with_opencv(run_oracle, model, outliers):
    thr = 20.0
    agreement, raw_agreement, err_ours, err_cv, err_truth_labels = [], [], [], [], []
    for seed in range(5):
        src, dst, good = cloud(100 + seed, 400, model, noise=3.0, outliers=outliers)
        out = ours(run_oracle, "ransac", model, src, dst, threshold_px=thr, seed=seed)
        assert out["found"]
        m = mat(out)
        mine = np.zeros(len(src), bool)
        mine[out["inliers"]] = True
        err_ours.append(corner_err(m, TRUTH[model]))
        err_truth_labels.append(float(np.mean(mine == good)))
        if model != "euclidean":
            m_cv, mask = cv_ransac(model, src, dst, thr)
            raw_agreement.append(float(np.mean(mine == mask.ravel().astype(bool))))
            theirs = np.linalg.norm(apply(m_cv, src) - dst, axis=1) < thr
            agreement.append(float(np.mean(mine == theirs)))
            err_cv.append(corner_err(m_cv, TRUTH[model]))
    print(
        f"\n[{model}, {outliers:.0%} outliers] inlier agreement with OpenCV: min "
        f"{min(agreement) if agreement else float('nan'):.4f} (raw OpenCV mask: "
        f"{min(raw_agreement) if raw_agreement else float('nan'):.4f}); with truth: min {min(err_truth_labels):.4f}; "
        f"corner error vs truth: ours max {max(err_ours):.3f} px, OpenCV max "
        f"{max(err_cv) if err_cv else float('nan'):.3f} px"
    )
    assert min(err_truth_labels) >= 0.98
    assert max(err_ours) < 3.0
    if agreement:
        assert min(agreement) >= 0.98
        assert min(raw_agreement) >= 0.95
        assert max(err_cv) < 6.0


def test_ransac_is_deterministic(run_oracle):
    src, dst, _ = cloud(7, 300, "affine", noise=2.0, outliers=0.5)
    a = ours(run_oracle, "ransac", "affine", src, dst, seed=42)
    b = ours(run_oracle, "ransac", "affine", src, dst, seed=42)
    assert a == b


def test_nearest_neighbours_match_numpy(run_oracle):
    rng = np.random.default_rng(3)
    q = rng.normal(size=(150, 64)).astype(np.float32)
    r = rng.normal(size=(230, 64)).astype(np.float32)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    out = run_oracle("oracle_ransac", {"op": "nn", "query": q.tolist(), "reference": r.tolist()})["matches"]
    d = np.sqrt(np.maximum(0, 2 - 2 * (q.astype(np.float64) @ r.T.astype(np.float64))))
    fwd = np.argsort(d, axis=1, kind="stable")
    rev = np.argsort(d.T, axis=1, kind="stable")
    worst = 0.0
    for i, m in enumerate(out):
        j = fwd[i, 0]
        assert m["query"] == i and m["reference"] == j
        assert m["mutual"] == (rev[j, 0] == i)
        for key, val in [
            ("distance", d[i, j]),
            ("second_distance", d[i, fwd[i, 1]]),
            ("reverse_distance", d[rev[j, 0], j]),
            ("reverse_second_distance", d[rev[j, 1], j]),
        ]:
            worst = max(worst, abs(m[key] - val))
    print(f"\nnearest neighbours vs numpy (f64): max distance difference {worst:.2e}")
    assert worst < 1e-5

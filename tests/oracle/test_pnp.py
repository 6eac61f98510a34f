"""Oracle: skyloc's planar PnP (src/geometry/pnp/) against OpenCV.

* IPPE: our closed-form planar pose (one homography over all points) against
  ``cv2.solvePnP(..., SOLVEPNP_IPPE)``; exact data must agree to round-off.
* LM: on all-inlier noisy data our RANSAC + Levenberg–Marquardt optimum and
  ``cv2.solvePnP(..., SOLVEPNP_ITERATIVE)`` minimise the same cost, so the
  camera centres must agree to 1 mm and the rotations to 1e-5 rad.
* RANSAC: with outliers, against ``cv2.solvePnPRansac`` (EPnP samples, then
  ITERATIVE on the inliers): inlier sets agree to >= 98 % and centres to a few cm.

Scenes are synthetic (seeded numpy): ground points on z = 0 seen by a camera
at a known heading and tilt; world frame east/north/up, camera OpenCV's.
"""
import numpy as np
import cv2
import pytest


def look_pose(heading_deg, tilt_deg, centre):
    """World->camera (R, t) for a roll-free camera looking along heading
    (clockwise from north), tilted forward from nadir (same as the Rust tests)."""
    h, t = np.radians(heading_deg), np.radians(tilt_deg)
    f = np.array([np.sin(h), np.cos(h), 0.0])
    right = np.array([np.cos(h), -np.sin(h), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    z = -up * np.cos(t) + f * np.sin(t)
    y = -(f * np.cos(t) + up * np.sin(t))
    R = np.stack([right, y, z])
    C = np.asarray(centre, float)
    return R, -R @ C


def make_scene(K, size, R, t, n, noise_px, outlier_frac, rng):
    w, h = size
    C = -R.T @ t
    Kinv = np.linalg.inv(K)
    world, image, inlier = [], [], []
    while len(world) < n:
        px = np.array([rng.uniform(-0.5, w - 0.5), rng.uniform(-0.5, h - 0.5)])
        d = R.T @ (Kinv @ np.array([px[0], px[1], 1.0]))
        if d[2] > -0.05 * np.linalg.norm(d):
            continue
        X = C + d * (-C[2] / d[2])
        X[2] = 0.0
        obs = px + rng.normal(0.0, noise_px, 2)
        is_out = rng.uniform() < outlier_frac
        if is_out:
            while True:
                q = np.array([rng.uniform(-0.5, w - 0.5), rng.uniform(-0.5, h - 0.5)])
                if np.linalg.norm(q - px) > 50.0:
                    obs = q
                    break
        world.append(X)
        image.append(obs)
        inlier.append(not is_out)
    return np.array(world), np.array(image), np.array(inlier)


def camera_json(K, size):
    return {"width": size[0], "height": size[1], "fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}


def payload(mode, K, size, world, image, **params):
    return {
        "mode": mode,
        "camera": camera_json(K, size),
        "image_px": image.tolist(),
        "world_m": world.tolist(),
        "params": params,
    }


def rot_angle(Ra, Rb):
    """Angle of Ra^T Rb in radians, accurate near zero (from the skew part)."""
    M = Ra.T @ Rb
    s = 0.5 * np.linalg.norm([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    c = 0.5 * (np.trace(M) - 1.0)
    return float(np.arctan2(s, c))


def cv_pose(rvec, tvec):
    R, _ = cv2.Rodrigues(rvec)
    t = tvec.reshape(3)
    return R, t, -R.T @ t


def cost(K, R, t, world, image):
    proj, _ = cv2.projectPoints(world, cv2.Rodrigues(R)[0], t, K, None)
    return float(np.sum((proj.reshape(-1, 2) - image) ** 2))


K1000 = np.array([[800.0, 0, 499.5], [0, 800.0, 374.5], [0, 0, 1]])
SIZE1000 = (1000, 750)
K_BRIGHTON = np.array([[2340.4, 0, 1999.5], [0, 2340.4, 1124.5], [0, 0, 1]])
SIZE_BRIGHTON = (4000, 2250)

POSES = [
    (0.0, 0.0, (12.0, 34.0, 40.0)),
    (180.0, 20.0, (-5.0, 3.0, 40.0)),
    (250.0, 45.0, (0.0, 0.0, 60.0)),
    (37.0, 30.0, (100.0, -40.0, 80.0)),
]


# Noise-free IPPE: our rotation against the true one, and against OpenCV's.
IPPE_EXACT_ROTATION_RAD = 1e-9
IPPE_VS_OPENCV_ROTATION_RAD = 1e-7


@pytest.mark.parametrize("noise", [0.0, 1.0])
def test_ippe_matches_opencv(run_oracle, noise):
    rng = np.random.default_rng(1)
    worst_c = worst_r = worst_truth_r = 0.0
    for heading, tilt, centre in POSES:
        R, t = look_pose(heading, tilt, centre)
        world, image, _ = make_scene(K1000, SIZE1000, R, t, 80, noise, 0.0, rng)
        ours = run_oracle("oracle_pnp", payload("ippe", K1000, SIZE1000, world, image))["poses"]
        assert ours, "no IPPE pose"
        ok, rvec, tvec = cv2.solvePnP(world, image, K1000, None, flags=cv2.SOLVEPNP_IPPE)
        assert ok
        Rc, tc, Cc = cv_pose(rvec, tvec)
        Ro = np.array(ours[0]["rotation"])
        Co = np.array(ours[0]["centre_m"])
        worst_c = max(worst_c, float(np.linalg.norm(Co - Cc)))
        worst_r = max(worst_r, rot_angle(Ro, Rc))
        if noise == 0.0:
            assert np.linalg.norm(Co - np.asarray(centre)) < 1e-6
            worst_truth_r = max(worst_truth_r, rot_angle(Ro, R))
    print(f"\nIPPE noise {noise} px: max centre diff {worst_c:.3e} m, max rotation diff {worst_r:.3e} rad")
    if noise == 0.0:
        # Exact data: ours recovers the true rotation to near machine precision, and agrees
        # with OpenCV within OpenCV's own error (its homography and Rodrigues round trip:
        # 1.5e-8 rad measured on an AVX2 machine, whose LAPACK kernels differ from AVX-512's).
        print(f"IPPE exact data: max rotation error against the truth {worst_truth_r:.3e} rad")
        assert worst_truth_r < IPPE_EXACT_ROTATION_RAD
        assert worst_c < 1e-6 and worst_r < IPPE_VS_OPENCV_ROTATION_RAD
    else:
        # Different homography estimators (DLT here, Harker–O'Leary in OpenCV): close, not equal.
        assert worst_c < 0.5 and worst_r < 5e-3


@pytest.mark.parametrize("K,size,noise", [(K1000, SIZE1000, 1.0), (K1000, SIZE1000, 2.0), (K_BRIGHTON, SIZE_BRIGHTON, 2.0)])
def test_lm_optimum_matches_iterative(run_oracle, K, size, noise):
    rng = np.random.default_rng(2)
    worst_c = worst_r = 0.0
    worst_cost = -np.inf
    for heading, tilt, centre in POSES:
        R, t = look_pose(heading, tilt, centre)
        world, image, _ = make_scene(K, size, R, t, 150, noise, 0.0, rng)
        out = run_oracle("oracle_pnp", payload("pnp", K, size, world, image, threshold_px=50.0, max_rmse_px=20.0))
        outcome = out["outcome"]
        assert outcome["status"] == "solved", outcome
        assert len(outcome["inliers"]) == len(world)
        Ro = np.array(outcome["pose"]["rotation"])
        to = np.array(outcome["pose"]["translation"])
        Co = np.array(outcome["centre_m"])
        ok, rvec, tvec = cv2.solvePnP(world, image, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        Rc, tc, Cc = cv_pose(rvec, tvec)
        worst_c = max(worst_c, float(np.linalg.norm(Co - Cc)))
        worst_r = max(worst_r, rot_angle(Ro, Rc))
        c_ours, c_cv = cost(K, Ro, to, world, image), cost(K, Rc, tc, world, image)
        worst_cost = max(worst_cost, (c_ours - c_cv) / c_cv)
        # Same cost function: ours is never meaningfully worse than OpenCV's.
        assert c_ours <= c_cv * (1 + 1e-9), (c_ours, c_cv)
    print(
        f"\nLM vs ITERATIVE ({size[0]}x{size[1]}, noise {noise} px): max centre diff {worst_c * 1000:.4f} mm, "
        f"max rotation diff {worst_r:.3e} rad, max relative cost (ours - cv2) / cv2 {worst_cost:.2e}"
    )
    assert worst_c <= 1e-3
    assert worst_r <= 1e-5


@pytest.mark.parametrize("outlier_frac", [0.3, 0.5])
def test_ransac_matches_solvepnpransac(run_oracle, outlier_frac):
    """OpenCV's default solvePnPRansac (EPnP on 5-point samples, then EPnP/LM on
    the inliers) is unreliable on exactly planar points: its EPnP control points
    degenerate. The asserted oracle therefore samples with AP3P (4 points, fine
    on planes) and refines cv2's own inlier set with SOLVEPNP_ITERATIVE; the
    default pipeline's result is only printed."""
    rng = np.random.default_rng(3)
    worst_c = 0.0
    worst_agree = 1.0
    default_worst_c = 0.0
    default_failures = 0
    thr = 10.0 * min(SIZE1000) / 500.0
    for k, (heading, tilt, centre) in enumerate(POSES):
        R, t = look_pose(heading, tilt, centre)
        world, image, truth = make_scene(K1000, SIZE1000, R, t, 300, 1.0, outlier_frac, rng)
        out = run_oracle("oracle_pnp", payload("pnp", K1000, SIZE1000, world, image, threshold_px=thr, seed=k))
        outcome = out["outcome"]
        assert outcome["status"] == "solved", outcome
        ours = set(outcome["inliers"])
        Co = np.array(outcome["centre_m"])
        assert np.linalg.norm(Co - np.asarray(centre)) < 0.5
        assert len(ours & set(np.flatnonzero(truth).tolist())) >= 0.98 * truth.sum()

        ok, _, _, inl = cv2.solvePnPRansac(
            world, image, K1000, None, iterationsCount=5000, reprojectionError=thr, confidence=0.99,
            flags=cv2.SOLVEPNP_AP3P,
        )
        assert ok and inl is not None
        idx = inl.reshape(-1)
        ok, rvec, tvec = cv2.solvePnP(world[idx], image[idx], K1000, None, flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        theirs = set(idx.tolist())
        _, _, Cc = cv_pose(rvec, tvec)
        worst_agree = min(worst_agree, len(ours & theirs) / len(ours | theirs))
        worst_c = max(worst_c, float(np.linalg.norm(Co - Cc)))

        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            world, image, K1000, None, iterationsCount=5000, reprojectionError=thr, confidence=0.99,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
        d = float(np.linalg.norm(Co - cv_pose(rvec, tvec)[2])) if ok else float("inf")
        default_worst_c = max(default_worst_c, d)
        default_failures += int(d > 0.5)
    print(
        f"\nRANSAC vs solvePnPRansac(AP3P)+ITERATIVE ({outlier_frac:.0%} outliers): min inlier Jaccard "
        f"{worst_agree:.4f}, max centre diff {worst_c * 1000:.4f} mm"
        f"\n  (default solvePnPRansac, EPnP kernel: max centre diff {default_worst_c:.2f} m, "
        f"{default_failures}/{len(POSES)} scenes off by > 0.5 m)"
    )
    assert worst_agree >= 0.98
    assert worst_c < 0.05

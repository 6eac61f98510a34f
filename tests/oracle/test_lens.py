"""Oracle: skyloc's lens model (src/imagery/lens.rs) against OpenCV, and dewarping in
the whole pipeline on a real photo whose distortion OpenCV applied.

* Distortion: ``cv2.projectPoints`` (rays at depth 1, no pose) of ideal pixels
  against ``Lens::distort_px``, for the 5- and 8-coefficient models.
* Undistortion: ``cv2.undistortPoints`` with a tight iteration criterion
  against ``Lens::undistort_px`` over the whole photo.
* A model that folds before the photo's corners is refused.
* Real photo: Brighton's DJI_0033 warped by OpenCV as a barrel lens would
  image it (``lens_photo.py``: ``cv2.remap`` at ``undistortPoints`` of every
  pixel), with the coefficients written into its DJI XMP as ``DewarpData``. ``skyloc locate``
  must dewarp it back to the pose it finds for the original photo; with
  ``--no-dewarp`` the pinhole is measurably off (printed and asserted worse).
  The warped copy lives in pytest's temporary folder only.
"""
import json
import subprocess

import cv2
import numpy as np
import pytest

from conftest import ROOT, _target_dir
from lens_photo import BARREL_D, BRIGHTON_K, barrel_photo, cv_undistort

# DJI's Phantom 4 RTK DewarpData (k1 k2 p1 p2 k3), on its own sensor and K.
P4RTK_K = np.array([[3659.78, 0, 2735.5 - 7.71], [0, 3653.17, 1823.5 + 45.9], [0, 0, 1]])
P4RTK_SIZE = (5472, 3648)
P4RTK_D = [-0.269478, 0.115681, -0.0000875619, -0.000306177, -0.0357628]
BRIGHTON_SIZE = (4000, 2250)
RATIONAL_D = [0.12, -0.03, 0.0004, 0.0002, 0.002, 0.35, -0.02, 0.004]


def camera_json(K, size):
    return {"width": size[0], "height": size[1], "fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}


def grid(size, n=25):
    w, h = size
    xs, ys = np.meshgrid(np.linspace(-0.5, w - 0.5, n), np.linspace(-0.5, h - 0.5, n))
    return np.stack([xs.ravel(), ys.ravel()], 1)


def cv_distort(K, D, ideal_px):
    rays = np.c_[(ideal_px[:, 0] - K[0, 2]) / K[0, 0], (ideal_px[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(ideal_px))]
    raw, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.array(D))
    return raw.reshape(-1, 2)


@pytest.mark.parametrize(
    "K,size,D",
    [(P4RTK_K, P4RTK_SIZE, P4RTK_D), (BRIGHTON_K, BRIGHTON_SIZE, BARREL_D), (BRIGHTON_K, BRIGHTON_SIZE, RATIONAL_D)],
    ids=["p4rtk", "barrel", "rational"],
)
def test_lens_matches_opencv(run_oracle, K, size, D):
    raw = grid(size)
    ideal_cv = cv_undistort(K, D, raw)
    # OpenCV's own round trip: where its iteration has not converged, skip the point.
    ok = np.linalg.norm(cv_distort(K, D, ideal_cv) - raw, axis=1) < 1e-6
    assert ok.mean() > 0.95, f"OpenCV's undistortPoints converged on {ok.mean():.0%} only"
    out = run_oracle(
        "oracle_lens",
        {"camera": camera_json(K, size), "distortion": D, "ideal_px": ideal_cv.tolist(), "raw_px": raw.tolist()},
    )
    assert "error" not in out, out
    ours_raw = np.array(out["raw_of_ideal"], dtype=float)
    ours_ideal = np.array(out["ideal_of_raw"], dtype=float)
    d_raw = np.linalg.norm(ours_raw - cv_distort(K, D, ideal_cv), axis=1)
    d_ideal = np.linalg.norm(ours_ideal - ideal_cv, axis=1)[ok]
    moved = np.linalg.norm(ideal_cv - raw, axis=1).max()
    print(f"\n{size}: distortion up to {moved:.1f} px; max |ours - cv2| distort {d_raw.max():.2e} px, undistort {d_ideal.max():.2e} px")
    assert moved > 50.0, "the test lens must distort noticeably"
    assert d_raw.max() < 1e-6
    assert d_ideal.max() < 1e-6


def test_a_model_that_folds_inside_the_photo_is_refused(run_oracle):
    # The P4RTK's coefficients on the wider 16:9 FC300S frame: the radial profile
    # r·k(r²) peaks before the corner (checked here with OpenCV: the corner's
    # undistortion does not round-trip).
    corner = np.array([[-0.5, -0.5]])
    back = cv_distort(BRIGHTON_K, P4RTK_D, cv_undistort(BRIGHTON_K, P4RTK_D, corner))
    assert np.linalg.norm(back - corner) > 1.0
    out = run_oracle("oracle_lens", {"camera": camera_json(BRIGHTON_K, BRIGHTON_SIZE), "distortion": P4RTK_D})
    assert out.get("kind") == "bad_input" and "folds" in out["error"], out


@pytest.fixture(scope="module")
def skyloc_bin():
    subprocess.run(["cargo", "build", "--quiet", "--bin", "skyloc"], cwd=ROOT, check=True)
    return _target_dir() / "debug" / "skyloc"


@pytest.fixture(scope="module")
def brighton_bundle(skyloc_bin, data_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("lens") / "brighton.skyb"
    subprocess.run(
        [str(skyloc_bin), "bundle", str(data_dir / "brighton-beach" / "reference"), "--out", str(out),
         "--tile-side-m", "40", "--max-keypoints", "512"],
        cwd=ROOT, check=True, capture_output=True,
    )
    return out


def locate(skyloc_bin, bundle, photo, *flags):
    out = subprocess.run(
        [str(skyloc_bin), "locate", str(photo), "--bundle", str(bundle), "--json", *flags],
        cwd=ROOT, capture_output=True, check=False,
    )
    return json.loads(out.stdout)


def test_a_real_photo_through_a_barrel_lens_is_dewarped_back(skyloc_bin, brighton_bundle, data_dir, tmp_path):
    source = data_dir / "brighton-beach" / "images" / "DJI_0033.JPG"
    warped = tmp_path / "DJI_0033_barrel.jpg"
    barrel_photo(source, warped)

    original = locate(skyloc_bin, brighton_bundle, source)
    dewarped = locate(skyloc_bin, brighton_bundle, warped)
    pinhole = locate(skyloc_bin, brighton_bundle, warped, "--no-dewarp")
    for name, r in [("original", original), ("dewarped", dewarped), ("pinhole", pinhole)]:
        print(f"\n{name}: {r['status']} {r.get('gps_error_m')} m, height {r.get('height_m')} m, "
              f"{r['inliers']} inliers, rmse {r.get('rmse_px')} px, intrinsics {r['intrinsics']}, notes {r['notes']}")
    assert original["status"] == "localized" and original["intrinsics"] == "sensor_width"
    assert dewarped["status"] == "localized", dewarped["reason"]
    assert dewarped["intrinsics"] == "dji_dewarp_data"
    assert dewarped["distortion"]["k1"] == BARREL_D[0]
    assert pinhole["intrinsics"] == "sensor_width" and pinhole["distortion"] is None

    def offset_m(a, b):
        n = (a["lat"] - b["lat"]) * 111_320.0
        e = (a["lon"] - b["lon"]) * 111_320.0 * np.cos(np.radians(a["lat"]))
        return float(np.hypot(e, n))

    assert dewarped["gps_error_m"] <= 5.0
    assert offset_m(dewarped, original) < 0.5
    dh = abs(dewarped["height_m"] - original["height_m"])
    assert dh < 0.75, f"dewarped height {dewarped['height_m']} vs original {original['height_m']}"
    assert dewarped["inliers"] >= 0.85 * original["inliers"]
    # The pinhole reading of the same pixels: the barrel shrinks the photo's edge, so
    # the pose comes out higher and with fewer inliers.
    if pinhole["status"] == "localized":
        assert abs(pinhole["height_m"] - original["height_m"]) > dh + 1.0
    assert pinhole["inliers"] < dewarped["inliers"]

//! Pooled planar RANSAC PnP with Levenberg–Marquardt refinement, a position
//! covariance and trust checks (spec §6.3–6.4, §9 rows 17–19).
//!
//! # Frames
//!
//! * **World**: a local metric frame (east, north, up) in metres
//!   ([`crate::geo::projection::LocalFrame`]). The points must lie on or near a
//!   *horizontal* plane `z = const` (tile keypoints lifted to the ground,
//!   normally `z = 0`). The solver subtracts the points' mean internally, so
//!   raw UTM magnitudes are also accepted (spec §9 row 17).
//! * **Camera**: OpenCV's (x right, y down, z forward). A [`Pose`] maps world
//!   to camera, `x_cam = R·X + t`; the camera centre is `C = −Rᵀt`.
//! * **Pixels**: the crate's pixel-centre convention ([`crate::imagery::camera`]).
//!
//! # Method
//!
//! 1. **Minimal solver**: 4 correspondences → normalized-DLT homography between
//!    the plane's (E, N) and normalized image coordinates → both poses of
//!    IPPE (Collins & Bartoli 2014, "Infinitesimal Plane-based Pose
//!    Estimation", IJCV 109(3)). Samples whose world or image points have
//!    three nearly collinear points are skipped ([`MIN_SAMPLE_SHAPE`]).
//! 2. **RANSAC**: samples from [`SplitMix64`](crate::rng::SplitMix64) with the caller's seed; a point
//!    is an inlier iff its squared reprojection error is ≤ threshold² and it
//!    is in front of the camera (OpenCV's rule); hypotheses with a sample
//!    point behind the camera or the camera not above the plane are dropped;
//!    the most inliers wins (ties: smaller inlier error sum). By default the
//!    whole sample budget is spent; with a smaller `min_iterations` the
//!    count adapts to the inlier ratio and `confidence` as in OpenCV
//!    ([`DEFAULT_MIN_ITERATIONS`]).
//! 3. **Refinement**: Levenberg–Marquardt on all inliers of
//!    `Σ ‖p − π(K(R·X + t))‖²` (pixels; the paper's Eq. (pnp), the cost of
//!    OpenCV's `SOLVEPNP_ITERATIVE`), over 6 DoF parametrized as a rotation
//!    perturbation and the camera centre C. It starts from the RANSAC pose and
//!    from both IPPE poses of all inliers, and keeps the lowest cost, so the
//!    planar two-fold ambiguity cannot leave it in the wrong minimum. Inliers
//!    are then recomputed and LM re-run while the set changes (at most
//!    [`MAX_INLIER_REFINEMENTS`] times).
//! 4. **Covariance**: `σ²(JᵀJ)⁻¹` at the optimum with `σ² = SSR / (2n − 6)`;
//!    the east/north block of C is reported directly.
//! 5. **Trust checks** turn a fix into [`PnpOutcome::Untrusted`] with a
//!    [`PnpRejection`]: too few inliers, camera not above the plane, inliers
//!    collinear or in a tiny image patch, RMSE too high, position too
//!    uncertain. Not enough evidence is never an `Err` and never a silent
//!    wrong fix.
//!
//! General (non-planar) 3-D scenes are **not** supported: world points whose
//! height varies by more than [`MAX_RELIEF_RATIO`] of their horizontal spread
//! are rejected with [`PnpRejection::NotPlanar`]. Smaller relief is fine: the
//! minimal solver ignores it, but scoring and LM use the full 3-D points.
//!
//! # Thresholds and image size
//!
//! The pixel thresholds ([`DEFAULT_REPROJECTION_THRESHOLD_PX`],
//! [`DEFAULT_MAX_RMSE_PX`]) are those of the paper's 500 × 500 query
//! ([`REFERENCE_IMAGE_SIZE_PX`]). For another image size use
//! [`PnpParams::scaled_for_image`].
//!
//! All trigonometry goes through `libm` and all linear algebra is plain
//! arithmetic and `sqrt`, so native and `wasm32` builds give identical bits.

// Negated comparisons (`!(x > 0.0)`) are deliberate throughout: they also
// reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod nadir;

mod covariance;
mod ippe;
mod outcome;
mod params;
mod pose;
mod problem;
mod ransac;
mod refine;
mod trust;

pub(crate) use crate::geometry::linalg::sym2_eigen;
pub(crate) use covariance::leave_one_cell_out;
pub use covariance::{jackknife_covariance, JACKKNIFE_GRID, JACKKNIFE_MIN_GROUPS};
pub use ippe::solve_planar_ippe;
pub use outcome::{PnpOutcome, PnpRejection, PnpSolution};
pub use params::{
    PnpParams, DEFAULT_CONFIDENCE, DEFAULT_LM_MAX_ITERATIONS, DEFAULT_MAX_ITERATIONS,
    DEFAULT_MAX_POSITION_STD_M, DEFAULT_MAX_RMSE_PX, DEFAULT_MIN_ITERATIONS,
    DEFAULT_REPROJECTION_THRESHOLD_PX, MAX_CORRESPONDENCES, MAX_INLIER_REFINEMENTS,
    MAX_LM_ITERATIONS, MAX_RANSAC_ITERATIONS, MAX_RELIEF_RATIO, MIN_IMAGE_SPREAD, MIN_INLIERS,
    MIN_SAMPLE_SHAPE, MIN_SAMPLE_SIZE, MIN_WORLD_ASPECT, REFERENCE_IMAGE_SIZE_PX,
};
pub use pose::Pose;
pub(crate) use trust::inlier_quality_check;

use crate::imagery::camera::Camera;
use crate::{Error, Result};

use covariance::make_solution;
use problem::prepare;
use ransac::run_ransac;
use refine::refine;
use trust::{scene_shape_check, trust_check};

/// One 2-D ↔ 3-D correspondence.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Correspondence {
    /// Query pixel, pixel-centre convention, in the image the [`Camera`]
    /// describes.
    pub image_px: [f64; 2],
    /// World point (east, north, up) in metres, local frame.
    pub world_m: [f64; 3],
}

/// Camera pose from 2-D ↔ 3-D correspondences of points on a horizontal
/// plane, by RANSAC over minimal planar samples and Levenberg–Marquardt
/// refinement (module docs).
///
/// Frames as in the module docs: pixels in the pixel-centre convention of
/// `camera`'s image, world points (east, north, up) in metres; the returned
/// [`Pose`] maps world to camera. Insufficient or inconsistent evidence
/// gives [`PnpOutcome::Untrusted`], never an error.
///
/// # Errors
///
/// [`Error::BadInput`] for an invalid `camera` or `params` or a non-finite
/// coordinate; [`Error::LimitExceeded`](crate::Error) for more than
/// [`MAX_CORRESPONDENCES`] correspondences.
///
/// # Example
///
/// ```
/// use nalgebra::Matrix3;
/// use skyloc::geometry::pnp::{solve_planar_pnp, Correspondence, PnpParams, Pose};
/// use skyloc::imagery::camera::Camera;
///
/// // A nadir camera 50 m above (10, −5), image top towards north.
/// let camera = Camera::new(1000, 750, 800.0, 800.0, 499.5, 374.5)?;
/// let nadir = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
/// let truth = Pose::from_centre(nadir, [10.0, -5.0, 50.0]);
/// let corr: Vec<Correspondence> = (0..80)
///     .map(|i| [10.0 + (i % 10) as f64 * 5.0 - 22.0, -5.0 + (i / 10) as f64 * 5.0 - 17.0, 0.0])
///     .map(|w| Correspondence { image_px: truth.project(&camera, w).unwrap(), world_m: w })
///     .collect();
/// let params = PnpParams::default().scaled_for_image(camera.width, camera.height);
/// let fix = solve_planar_pnp(&corr, &camera, &params)?;
/// let solution = fix.solved().expect("a trusted fix");
/// assert!((solution.centre_m[0] - 10.0).abs() < 1e-3);
/// assert!((solution.centre_m[2] - 50.0).abs() < 1e-3);
/// assert_eq!(solution.inliers.len(), 80);
/// # Ok::<(), skyloc::Error>(())
/// ```
pub fn solve_planar_pnp(
    correspondences: &[Correspondence],
    camera: &Camera,
    params: &PnpParams,
) -> Result<PnpOutcome> {
    camera.validate()?;
    params.validate()?;
    let untrusted = |rejection| Ok(PnpOutcome::Untrusted { rejection, best: None });
    let needed = params.min_inliers.max(MIN_SAMPLE_SIZE);
    check_correspondence_count(correspondences)?;
    let problem = prepare(correspondences, camera)?;
    let n = problem.world.len();
    if n < needed {
        return untrusted(PnpRejection::TooFewCorrespondences { needed, got: n });
    }
    if let Some(rejection) = scene_shape_check(&problem) {
        return untrusted(rejection);
    }

    let thr2 = params.threshold_px * params.threshold_px;
    let ransac = run_ransac(&problem, params, thr2);
    let Some(best) = ransac.best else {
        let rejection = if ransac.cheirality_failures > 0 {
            PnpRejection::BehindCamera
        } else {
            PnpRejection::Degenerate { reason: "no minimal sample was non-degenerate".into() }
        };
        return untrusted(rejection);
    };

    let Some(fit) = refine(&problem, best.pose, thr2, params.lm_max_iterations) else {
        let got = best.count;
        let rejection = if got < needed {
            PnpRejection::TooFewInliers { needed, got }
        } else {
            PnpRejection::Degenerate {
                reason: "the normal matrix of the refinement is singular".into(),
            }
        };
        return untrusted(rejection);
    };

    let solution = make_solution(&problem, &fit, ransac.iterations, params.lm_max_iterations);
    let rejection = trust_check(&problem, &fit, &solution, params, needed);
    Ok(match rejection {
        None => PnpOutcome::Solved(solution),
        Some(rejection) => PnpOutcome::Untrusted { rejection, best: Some(solution) },
    })
}

/// [`Error::LimitExceeded`](crate::Error) when there are more than
/// [`MAX_CORRESPONDENCES`] correspondences.
pub(crate) fn check_correspondence_count(correspondences: &[Correspondence]) -> Result<()> {
    if correspondences.len() > MAX_CORRESPONDENCES {
        return Err(Error::limit(
            "PnP correspondences",
            MAX_CORRESPONDENCES as u64,
            correspondences.len() as u64,
        ));
    }
    Ok(())
}

#[cfg(test)]
mod test_support;

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::geometry::pnp::test_support::*;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn nadir_noise_free_is_exact_at_every_heading() {
        let cam = cam1000();
        for h in [0.0, 90.0, 180.0, 271.0] {
            let truth = look_pose(h, 0.0, [12.0, 34.0, 40.0]);
            for n in [30, 500] {
                let s = scene(&cam, &truth, n, 0.0, 0.0, 1);
                let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
                let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
                assert!(dist(sol.centre_m, truth.centre()) < 1e-3, "{:?}", sol.centre_m);
                assert!(angle_diff(sol.heading_deg, h) < 1e-4, "{}", sol.heading_deg);
                assert!(sol.tilt_deg < 1e-4);
                assert_eq!(sol.inliers.len(), n);
                assert!(sol.rmse_px < 1e-6);
            }
        }
    }

    #[test]
    fn tilted_noisy_scenes_with_outliers_are_recovered() {
        let cam = cam1000();
        let cases = [
            (0.0, 20.0, 300, 0.5, 0.3),
            (180.0, 30.0, 300, 1.0, 0.4),
            (250.0, 45.0, 200, 2.0, 0.5),
            (37.0, 35.0, 500, 1.0, 0.5),
            (123.0, 0.0, 100, 2.0, 0.3),
        ];
        for (k, &(h, t, n, noise, out_frac)) in cases.iter().enumerate() {
            let truth = look_pose(h, t, [-20.0, 7.0, 40.0]);
            let s = scene(&cam, &truth, n, noise, out_frac, 100 + k as u64);
            let p = PnpParams { seed: k as u64, ..params_for(&cam) };
            let out = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
            let sol = out.solved().unwrap_or_else(|| panic!("case {k}: {out:?}"));
            let err = dist(sol.centre_m, truth.centre());
            assert!(err < 1.0, "case {k}: centre error {err} m");
            assert!(angle_diff(sol.heading_deg, h) < 1.0, "case {k}: heading {}", sol.heading_deg);
            assert!((sol.tilt_deg - t).abs() < 1.0, "case {k}: tilt {}", sol.tilt_deg);
            let true_in = s.is_inlier.iter().filter(|&&b| b).count();
            let found_true = sol.inliers.iter().filter(|&&i| s.is_inlier[i]).count();
            assert!(found_true as f64 >= 0.98 * true_in as f64, "case {k}: {found_true}/{true_in}");
            assert!(sol.inliers.len() - found_true <= 3, "case {k}: outliers accepted");
            // The predicted uncertainty covers the error.
            assert!(
                err < 5.0 * sol.position_std_m().max(0.01),
                "case {k}: {err} vs σ {}",
                sol.position_std_m()
            );
        }
    }

    #[test]
    fn brighton_like_camera_with_scaled_threshold() {
        let (cam, _) =
            Camera::from_exif(4000, 2250, Some(3.61), Some(20.0), Some("FC300S")).unwrap();
        let truth = look_pose(212.0, 1.0, [100.0, -50.0, 40.0]);
        let s = scene(&cam, &truth, 400, 4.0, 0.4, 5);
        let p = params_for(&cam);
        assert!((p.threshold_px - 45.0).abs() < 1e-12);
        let out = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
        assert!(dist(sol.centre_m, truth.centre()) < 0.2, "{:?}", sol.centre_m);
        assert!(angle_diff(sol.heading_deg, 212.0) < 0.5);
    }

    #[test]
    fn utm_sized_coordinates_give_the_same_fix() {
        let cam = cam1000();
        let truth = look_pose(300.0, 15.0, [0.0, 0.0, 40.0]);
        let s = scene(&cam, &truth, 150, 1.0, 0.3, 21);
        let p = params_for(&cam);
        let local = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        let shifted: Vec<Correspondence> = s
            .corr
            .iter()
            .map(|c| Correspondence {
                world_m: [c.world_m[0] + 587_000.0, c.world_m[1] + 5_187_000.0, 0.0],
                ..*c
            })
            .collect();
        let utm = solve_planar_pnp(&shifted, &cam, &p).unwrap();
        let (a, b) = (local.solved().unwrap(), utm.solved().unwrap());
        let moved = [a.centre_m[0] + 587_000.0, a.centre_m[1] + 5_187_000.0, a.centre_m[2]];
        assert!(dist(moved, b.centre_m) < 1e-4, "{:?} vs {:?}", moved, b.centre_m);
        assert_eq!(a.inliers, b.inliers);
    }

    #[test]
    fn a_plane_at_constant_height_is_handled() {
        let cam = cam1000();
        let truth = look_pose(77.0, 20.0, [0.0, 0.0, 40.0]);
        let mut s = scene(&cam, &truth, 100, 0.0, 0.2, 14);
        for c in &mut s.corr {
            c.world_m[2] += 150.0;
        }
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
        let c = truth.centre();
        assert!(dist(sol.centre_m, [c[0], c[1], c[2] + 150.0]) < 1e-3, "{:?}", sol.centre_m);
    }

    #[test]
    fn invalid_input_is_an_error() {
        let cam = cam1000();
        let truth = look_pose(0.0, 0.0, [0.0, 0.0, 40.0]);
        let mut s = scene(&cam, &truth, 20, 0.0, 0.0, 16);
        let p = params_for(&cam);
        for bad in [
            PnpParams { threshold_px: 0.0, ..p },
            PnpParams { threshold_px: f64::NAN, ..p },
            PnpParams { confidence: 1.0, ..p },
            PnpParams { max_iterations: 0, ..p },
            PnpParams { max_iterations: MAX_RANSAC_ITERATIONS + 1, ..p },
            PnpParams { min_iterations: u32::MAX, ..p },
            PnpParams { lm_max_iterations: MAX_LM_ITERATIONS + 1, ..p },
            PnpParams { min_inliers: 3, ..p },
            PnpParams { max_rmse_px: -1.0, ..p },
        ] {
            assert!(solve_planar_pnp(&s.corr, &cam, &bad).is_err(), "{bad:?}");
        }
        let bad_cam = Camera { fx: 0.0, ..cam };
        assert!(solve_planar_pnp(&s.corr, &bad_cam, &p).is_err());
        s.corr[3].world_m[0] = f64::INFINITY;
        assert!(solve_planar_pnp(&s.corr, &cam, &p).is_err());
        assert!(solve_planar_ippe(&s.corr, &cam).is_err());
        assert!(matches!(
            solve_planar_pnp(&[], &cam, &p).unwrap(),
            PnpOutcome::Untrusted { rejection: PnpRejection::TooFewCorrespondences { .. }, .. }
        ));
    }

    /// OrthoLoC's demo frame: real oblique intrinsics and pose, synthetic
    /// ground points. Needs the real data folder (fails without it).
    #[test]
    fn ortholoc_demo_pose_is_recovered() {
        let root =
            std::env::var("SKYLOC_DATA").map(std::path::PathBuf::from).unwrap_or_else(|_| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
            });
        let dir = root.join("ortholoc-demo/gt");
        let (Ok(k), Ok(e)) = (
            std::fs::read_to_string(dir.join("urban_residential_intrinsics.json")),
            std::fs::read_to_string(dir.join("urban_residential_extrinsics.json")),
        ) else {
            panic!("ortholoc-demo not found under {} (set SKYLOC_DATA)", root.display());
        };
        let k: serde_json::Value = serde_json::from_str(&k).unwrap();
        let e: serde_json::Value = serde_json::from_str(&e).unwrap();
        let kk = |r: usize, c: usize| k["intrinsics"][r][c].as_f64().unwrap();
        let ee = |r: usize, c: usize| e["pose_w2c"][r][c].as_f64().unwrap();
        let cam = Camera::new(1024, 768, kk(0, 0), kk(1, 1), kk(0, 2), kk(1, 2)).unwrap();
        let r = Matrix3::from_fn(ee);
        // The file's R is orthonormal to ~1e-7; project it onto SO(3).
        let svd = r.svd(true, true);
        let r = svd.u.unwrap() * svd.v_t.unwrap();
        let truth = Pose { rotation: r, translation: Vector3::new(ee(0, 3), ee(1, 3), ee(2, 3)) };
        let c = truth.centre();
        assert!(dist(c, [-61.81, -16.03, 83.17]) < 0.01, "{c:?}");
        assert!((truth.tilt_deg() - 24.7).abs() < 0.1, "{}", truth.tilt_deg());
        let s = scene(&cam, &truth, 300, 1.0, 0.4, 18);
        let out =
            solve_planar_pnp(&s.corr, &cam, &PnpParams { seed: 5, ..params_for(&cam) }).unwrap();
        let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
        assert!(dist(sol.centre_m, c) < 0.5, "{:?} vs {c:?}", sol.centre_m);
        assert!(rotation_angle(&sol.pose.rotation, &truth.rotation) < 0.01);
        assert!(angle_diff(sol.heading_deg, truth.heading_deg()) < 0.5);
    }
}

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
//! 2. **RANSAC**: samples from [`SplitMix64`] with the caller's seed; a point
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
pub use params::*;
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
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    const PI: f64 = std::f64::consts::PI;

    /// Camera looking along `heading_deg` (clockwise from north), tilted
    /// `tilt_deg` forward from nadir, no roll, centred at `centre`.
    fn look_pose(heading_deg: f64, tilt_deg: f64, centre: [f64; 3]) -> Pose {
        let (h, t) = (heading_deg.to_radians(), tilt_deg.to_radians());
        let f = Vector3::new(h.sin(), h.cos(), 0.0);
        let right = Vector3::new(h.cos(), -h.sin(), 0.0);
        let up = Vector3::z();
        let z = -up * t.cos() + f * t.sin();
        let y = -(f * t.cos() + up * t.sin());
        let r = Matrix3::from_rows(&[right.transpose(), y.transpose(), z.transpose()]);
        Pose::from_centre(r, centre)
    }

    fn gauss(rng: &mut SplitMix64) -> f64 {
        let u1 = rng.next_f64().max(1e-300);
        let u2 = rng.next_f64();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }

    struct Scene {
        corr: Vec<Correspondence>,
        is_inlier: Vec<bool>,
    }

    /// Ground points (z = 0) seen by `pose` at uniformly random pixels of the
    /// region `[x0, x1] × [y0, y1]` (fractions of the image), pixel noise σ,
    /// and a fraction of outliers moved ≥ 50 px at random.
    #[allow(clippy::too_many_arguments)]
    fn scene_in(
        cam: &Camera,
        pose: &Pose,
        n: usize,
        noise_px: f64,
        outlier_frac: f64,
        seed: u64,
        region: [f64; 4],
    ) -> Scene {
        let mut rng = SplitMix64::new(seed);
        let c = Vector3::from(pose.centre());
        let mut corr = Vec::new();
        let mut is_inlier = Vec::new();
        while corr.len() < n {
            let x = (region[0] + (region[1] - region[0]) * rng.next_f64()) * cam.width as f64 - 0.5;
            let y =
                (region[2] + (region[3] - region[2]) * rng.next_f64()) * cam.height as f64 - 0.5;
            let d = pose.rotation.transpose() * Vector3::from(cam.unproject_ray([x, y]));
            if d.z > -0.05 {
                continue;
            }
            let w = c + d * (-c.z / d.z);
            let outlier = rng.next_f64() < outlier_frac;
            let mut px = [x + noise_px * gauss(&mut rng), y + noise_px * gauss(&mut rng)];
            if outlier {
                loop {
                    let q = [
                        rng.next_f64() * cam.width as f64 - 0.5,
                        rng.next_f64() * cam.height as f64 - 0.5,
                    ];
                    if (q[0] - x).hypot(q[1] - y) > 50.0 {
                        px = q;
                        break;
                    }
                }
            }
            corr.push(Correspondence { image_px: px, world_m: [w.x, w.y, 0.0] });
            is_inlier.push(!outlier);
        }
        Scene { corr, is_inlier }
    }

    fn scene(
        cam: &Camera,
        pose: &Pose,
        n: usize,
        noise_px: f64,
        outlier_frac: f64,
        seed: u64,
    ) -> Scene {
        scene_in(cam, pose, n, noise_px, outlier_frac, seed, [0.0, 1.0, 0.0, 1.0])
    }

    fn cam1000() -> Camera {
        Camera::new(1000, 750, 800.0, 800.0, 499.5, 374.5).unwrap()
    }

    fn params_for(cam: &Camera) -> PnpParams {
        PnpParams::default().scaled_for_image(cam.width, cam.height)
    }

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    fn angle_diff(a: f64, b: f64) -> f64 {
        let d = (a - b).rem_euclid(360.0);
        d.min(360.0 - d)
    }

    fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        let m = a.transpose() * b;
        (((m.trace() - 1.0) / 2.0).clamp(-1.0, 1.0)).acos()
    }

    #[test]
    fn jackknife_covariance_is_the_scaled_scatter_of_the_group_fits() {
        let cov = jackknife_covariance(&[[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]).unwrap();
        let want = [[16.0 / 9.0, -8.0 / 9.0], [-8.0 / 9.0, 16.0 / 9.0]];
        for a in 0..2 {
            for b in 0..2 {
                assert!((cov[a][b] - want[a][b]).abs() < 1e-12, "{cov:?}");
            }
        }
        assert_eq!(jackknife_covariance(&[[0.0, 0.0], [1.0, 1.0]]), None);
        assert_eq!(jackknife_covariance(&[[0.0, 0.0], [1.0, 1.0], [f64::NAN, 0.0]]), None);
        // Groups are the photo cells that hold inliers; each list leaves one out.
        let cam = cam1000();
        let px = [[10.0, 10.0], [990.0, 10.0], [20.0, 20.0], [500.0, 740.0]];
        let sets = leave_one_cell_out(&[0, 1, 2, 3], |i| px[i], &cam);
        assert_eq!(sets, vec![vec![1, 3], vec![0, 2, 3], vec![0, 1, 2]]);
    }

    #[test]
    fn a_shared_error_in_part_of_the_view_is_covered_by_the_jackknife_only() {
        // A tilted view whose left third sees ground registered 3 m off (a tile
        // misplaced, or matches on a roof): the pose moves by more than the
        // first-order covariance of 1 px noise allows; the region jackknife sees it.
        let cam = cam1000();
        let truth = look_pose(30.0, 25.0, [0.0, 0.0, 80.0]);
        let mut sc = scene(&cam, &truth, 240, 1.0, 0.0, 11);
        for c in sc.corr.iter_mut().filter(|c| c.image_px[0] < 333.0) {
            c.world_m[1] += 3.0;
        }
        let out = solve_planar_pnp(&sc.corr, &cam, &params_for(&cam)).unwrap();
        let PnpOutcome::Solved(s) = out else { panic!("{out:?}") };
        let err = (s.centre_m[0] - truth.centre()[0]).hypot(s.centre_m[1] - truth.centre()[1]);
        let sigma = |c: [[f64; 2]; 2]| {
            let half = (c[0][0] - c[1][1]) / 2.0;
            ((c[0][0] + c[1][1]) / 2.0 + (half * half + c[0][1] * c[0][1]).sqrt()).sqrt()
        };
        let first = sigma(s.covariance_en_m2);
        let jack = sigma(s.jackknife_covariance_en_m2.unwrap());
        assert!(err > 2.45 * first, "error {err} m, first-order σ {first} m");
        assert!(err < 2.45 * jack, "error {err} m, jackknife σ {jack} m");
        // Without the shared error the two agree in size.
        let clean = scene(&cam, &truth, 240, 1.0, 0.0, 11);
        let PnpOutcome::Solved(c) = solve_planar_pnp(&clean.corr, &cam, &params_for(&cam)).unwrap()
        else {
            panic!("clean scene not solved")
        };
        let ratio = sigma(c.jackknife_covariance_en_m2.unwrap()) / sigma(c.covariance_en_m2);
        assert!((0.3..3.0).contains(&ratio), "jackknife / first-order σ {ratio}");
    }

    #[test]
    fn a_rejection_never_reads_as_a_value_exceeding_itself() {
        let r = PnpRejection::HighRmse { rmse_px: 20.5712, max_px: 20.5699 };
        assert_eq!(r.to_string(), "inlier RMSE 20.571 px exceeds 20.570 px");
        let r = PnpRejection::Uncertain { std_m: 30.0, max_m: 25.0 };
        assert_eq!(r.to_string(), "position standard deviation 30.00 m exceeds 25.00 m");
    }

    #[test]
    fn look_pose_matches_heading_and_tilt_definitions() {
        for (h, t) in
            [(0.0, 0.0), (90.0, 0.0), (180.0, 30.0), (250.0, 45.0), (359.0, 89.0), (10.0, 90.0)]
        {
            let p = look_pose(h, t, [0.0, 0.0, 40.0]);
            assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
            assert!(angle_diff(p.heading_deg(), h) < 1e-9, "{h} {t}: {}", p.heading_deg());
            assert!((p.tilt_deg() - t).abs() < 1e-9);
        }
        // Nadir, image top towards north: camera x = east, y = south, z = down.
        let p = look_pose(0.0, 0.0, [0.0, 0.0, 1.0]);
        assert!(
            (p.rotation - Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)).norm()
                < 1e-12
        );
        // The fallback branch: z − y vertical (upside-down camera looking 45° down).
        let r = Matrix3::from_rows(&[
            Vector3::new(-1.0, 0.0, 0.0).transpose(),
            Vector3::new(0.0, (0.5f64).sqrt(), (0.5f64).sqrt()).transpose(),
            Vector3::new(0.0, (0.5f64).sqrt(), -(0.5f64).sqrt()).transpose(),
        ]);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        let p = Pose { rotation: r, translation: Vector3::zeros() };
        assert!(angle_diff(p.heading_deg(), 180.0) < 1e-9, "{}", p.heading_deg());
    }

    #[test]
    fn jacobi_finds_the_null_vector() {
        let mut rng = SplitMix64::new(3);
        let rows: Vec<[f64; 9]> =
            (0..8).map(|_| std::array::from_fn(|_| rng.next_f64() - 0.5)).collect();
        // A random 8×9 system has a one-dimensional null space.
        let mut ata = [[0.0; 9]; 9];
        for r in &rows {
            for a in 0..9 {
                for b in 0..9 {
                    ata[a][b] += r[a] * r[b];
                }
            }
        }
        let h = jacobi_min_eigenvector(ata);
        let norm = h.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12);
        for r in &rows {
            let dot: f64 = r.iter().zip(&h).map(|(a, b)| a * b).sum();
            assert!(dot.abs() < 1e-10, "{dot}");
        }
    }

    #[test]
    fn ippe_recovers_an_exact_pose_from_four_points() {
        let cam = cam1000();
        for (h, t) in [(0.0, 0.0), (33.0, 25.0), (180.0, 45.0), (300.0, 10.0)] {
            let truth = look_pose(h, t, [5.0, -3.0, 40.0]);
            let s = scene(&cam, &truth, 4, 0.0, 0.0, 11);
            let poses = solve_planar_ippe(&s.corr, &cam).unwrap();
            assert!(!poses.is_empty());
            let best = &poses[0];
            assert!(dist(best.centre(), truth.centre()) < 1e-6, "{:?}", best.centre());
            assert!(rotation_angle(&best.rotation, &truth.rotation) < 1e-8);
        }
    }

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
    fn covariance_matches_the_spread_over_noise_draws() {
        let cam = cam1000();
        let truth = look_pose(60.0, 25.0, [0.0, 0.0, 40.0]);
        let draws = 80;
        let mut errs = Vec::new();
        let mut predicted = [[0.0; 2]; 2];
        for seed in 0..draws {
            let s = scene(&cam, &truth, 60, 2.0, 0.0, 1000 + seed);
            let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
            let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
            let c = truth.centre();
            errs.push([sol.centre_m[0] - c[0], sol.centre_m[1] - c[1]]);
            for a in 0..2 {
                for b in 0..2 {
                    predicted[a][b] += sol.covariance_en_m2[a][b] / draws as f64;
                }
            }
        }
        let mut observed = [[0.0; 2]; 2];
        for e in &errs {
            for a in 0..2 {
                for b in 0..2 {
                    observed[a][b] += e[a] * e[b] / draws as f64;
                }
            }
        }
        let ratio = (observed[0][0] + observed[1][1]) / (predicted[0][0] + predicted[1][1]);
        assert!((0.6..1.6).contains(&ratio), "observed {observed:?} predicted {predicted:?}");
        for a in 0..2 {
            let r = observed[a][a] / predicted[a][a];
            assert!((0.5..2.0).contains(&r), "axis {a}: {r}");
        }
    }

    #[test]
    fn same_seed_same_result() {
        let cam = cam1000();
        let truth = look_pose(10.0, 30.0, [3.0, 4.0, 50.0]);
        let s = scene(&cam, &truth, 200, 1.0, 0.5, 9);
        let p = PnpParams { seed: 42, ..params_for(&cam) };
        let a = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        let b = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        assert_eq!(a, b);
        let c = solve_planar_pnp(&s.corr, &cam, &PnpParams { seed: 43, ..p }).unwrap();
        let (sa, sc) = (a.solved().unwrap(), c.solved().unwrap());
        assert!(dist(sa.centre_m, sc.centre_m) < 0.05);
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
    fn collinear_points_are_untrusted() {
        let cam = cam1000();
        let truth = look_pose(0.0, 0.0, [0.0, 0.0, 40.0]);
        let corr: Vec<Correspondence> = (0..50)
            .map(|i| {
                let w = [-20.0 + i as f64 * 0.8, 3.0, 0.0];
                Correspondence { image_px: truth.project(&cam, w).unwrap(), world_m: w }
            })
            .collect();
        let out = solve_planar_pnp(&corr, &cam, &params_for(&cam)).unwrap();
        assert!(
            matches!(out, PnpOutcome::Untrusted { rejection: PnpRejection::Degenerate { .. }, .. }),
            "{out:?}"
        );
    }

    #[test]
    fn too_few_points_or_inliers_are_untrusted() {
        let cam = cam1000();
        let truth = look_pose(45.0, 20.0, [0.0, 0.0, 40.0]);
        let s = scene(&cam, &truth, 4, 0.5, 0.0, 2);
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        assert_eq!(
            out,
            PnpOutcome::Untrusted {
                rejection: PnpRejection::TooFewCorrespondences { needed: 6, got: 4 },
                best: None
            }
        );
        // Five good points and fifteen outliers: at most five inliers.
        let mut s = scene(&cam, &truth, 5, 0.5, 0.0, 3);
        s.corr.extend(scene(&cam, &truth, 15, 0.0, 1.0, 4).corr);
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        assert!(out.solved().is_none(), "{out:?}");
    }

    #[test]
    fn a_tiny_image_patch_is_untrusted() {
        let cam = cam1000();
        let truth = look_pose(0.0, 30.0, [0.0, 0.0, 40.0]);
        let s = scene_in(&cam, &truth, 100, 1.0, 0.0, 8, [0.5, 0.53, 0.5, 0.53]);
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        match &out {
            PnpOutcome::Untrusted { .. } => {}
            PnpOutcome::Solved(sol) => panic!("tiny patch trusted: {sol:?}"),
        }
    }

    #[test]
    fn mirrored_world_is_not_solved() {
        let cam = cam1000();
        let truth = look_pose(0.0, 10.0, [0.0, 0.0, 40.0]);
        let mut s = scene(&cam, &truth, 100, 0.5, 0.0, 12);
        for c in &mut s.corr {
            c.world_m[1] = -c.world_m[1];
        }
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        assert!(out.solved().is_none(), "{out:?}");
    }

    #[test]
    fn non_planar_points_are_rejected() {
        let cam = cam1000();
        let truth = look_pose(0.0, 0.0, [0.0, 0.0, 40.0]);
        let mut s = scene(&cam, &truth, 60, 0.0, 0.0, 13);
        for (i, c) in s.corr.iter_mut().enumerate() {
            c.world_m[2] = if i % 2 == 0 { 8.0 } else { -8.0 };
        }
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        assert!(
            matches!(out, PnpOutcome::Untrusted { rejection: PnpRejection::NotPlanar { .. }, .. }),
            "{out:?}"
        );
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
    fn high_rmse_is_untrusted() {
        let cam = cam1000();
        let truth = look_pose(0.0, 20.0, [0.0, 0.0, 40.0]);
        let s = scene(&cam, &truth, 200, 3.0, 0.0, 15);
        let p = PnpParams { max_rmse_px: 2.0, ..params_for(&cam) };
        let out = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        match out {
            PnpOutcome::Untrusted {
                rejection: PnpRejection::HighRmse { rmse_px, .. },
                best: Some(best),
            } => {
                assert!(rmse_px > 3.0 && rmse_px < 5.5, "{rmse_px}");
                assert!(dist(best.centre_m, truth.centre()) < 1.0);
            }
            other => panic!("{other:?}"),
        }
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

    #[test]
    fn the_whole_sample_budget_is_spent_unless_the_adaptive_stop_is_allowed() {
        let cam = cam1000();
        let truth = look_pose(30.0, 20.0, [5.0, -3.0, 80.0]);
        let s = scene(&cam, &truth, 120, 0.5, 0.3, 7);
        let solve = |p: &PnpParams| match solve_planar_pnp(&s.corr, &cam, p).unwrap() {
            PnpOutcome::Solved(sol) => sol,
            other => panic!("{other:?}"),
        };
        let whole = solve(&params_for(&cam));
        assert_eq!(whole.iterations, DEFAULT_MAX_ITERATIONS);
        let adaptive = solve(&PnpParams { min_iterations: 0, ..params_for(&cam) });
        assert!(adaptive.iterations < 200, "{} samples", adaptive.iterations);
        assert!(whole.inliers.len() >= adaptive.inliers.len());
    }

    #[test]
    fn ransac_iteration_count_follows_opencv() {
        assert_eq!(ransac_iterations_needed(0.99, 1.0, 4, 5000), 0);
        // log(0.01) / log(1 − 0.5⁴) = 71.4.
        assert_eq!(ransac_iterations_needed(0.99, 0.5, 4, 5000), 71);
        assert_eq!(ransac_iterations_needed(0.99, 0.5, 2, 5000), 16);
        assert_eq!(ransac_iterations_needed(0.99, 0.0, 4, 5000), 5000);
        assert_eq!(ransac_iterations_needed(0.99, 0.05, 4, 5000), 5000);
    }

    #[test]
    fn outcome_serializes_with_tags() {
        let r = PnpOutcome::Untrusted { rejection: PnpRejection::BehindCamera, best: None };
        let j = serde_json::to_value(&r).unwrap();
        assert_eq!(j["status"], "untrusted");
        assert_eq!(j["rejection"]["kind"], "behind_camera");
        let cam = cam1000();
        let truth = look_pose(0.0, 0.0, [0.0, 0.0, 40.0]);
        let s = scene(&cam, &truth, 20, 0.0, 0.0, 17);
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        let j = serde_json::to_value(&out).unwrap();
        assert_eq!(j["status"], "solved");
        assert_eq!(j["pose"]["rotation"].as_array().map(|a| a.len()), Some(3));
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

    #[test]
    fn thresholds_follow_the_coarser_of_photo_size_and_feature_resolution() {
        let p = PnpParams::default();
        let by_size = p.scaled_for_image(4000, 2250);
        assert!((by_size.threshold_px - p.threshold_px * 4.5).abs() < 1e-9);
        // Seen at 1/26 of its size (coarser than 500 px): 26× the thresholds.
        let coarse = p.scaled_for_features(4000, 2250, 26.0);
        assert!((coarse.threshold_px - p.threshold_px * 26.0).abs() < 1e-9);
        assert!((coarse.max_rmse_px - p.max_rmse_px * 26.0).abs() < 1e-9);
        // Seen finer than the paper's 500 px query: never below the size scaling.
        assert_eq!(p.scaled_for_features(4000, 2250, 2.0), by_size);
        assert_eq!(p.scaled_for_features(4000, 2250, f64::NAN), by_size);
        assert_eq!(p.scaled_for_features(4000, 2250, 0.0), by_size);
    }
}

//! Planar PnP for a camera known to look straight down: 4 DoF instead of 6.
//!
//! Gimbal-stabilized UAV cameras record their attitude (DJI XMP
//! `GimbalPitchDegree` −90 = nadir). For such a photo of nearly flat ground
//! the general 6-DoF planar PnP ([`crate::geometry::pnp::solve_planar_pnp`]) is poorly
//! conditioned: a small tilt and a horizontal shift of the camera move the
//! image almost alike, so with the coarse keypoints of a 0.5 m/px reference
//! the tilt absorbs noise and the centre moves by `height · tan(tilt)`
//! (measured on the Brighton photos: tilts of 5–46° for a nadir gimbal,
//! errors growing as 40 m · tan(tilt), 5–41 m). Knowing the vertical removes
//! that ambiguity — the "known vertical direction" absolute-pose problem
//! (Kukelova, Bujnak & Pajdla, ACCV 2010), here in its planar, zero-tilt form.
//!
//! # Model
//!
//! Frames as in [`crate::geometry::pnp`]. A nadir camera with heading ψ (azimuth of
//! image-up, clockwise from north) has rows x = (cos ψ, −sin ψ, 0),
//! y = (−sin ψ, −cos ψ, 0), z = (0, 0, −1) in world axes. A ground point
//! `g = (E, N)` at height `z₀` seen from `C = (Cₑ, Cₙ, z₀ + H)` has normalized
//! image coordinates `(xₙ, yₙ)` with
//!
//! `u = xₙ − i·yₙ = α·g + β`, `α = e^{iψ} / H`, `β = −α·C`
//!
//! in complex numbers: a 2-D similarity, linear in `α, β`. Its residuals are
//! exactly the normalized reprojection errors, so least squares on `α, β` is
//! the maximum-likelihood pose under pixel noise (for `fx = fy`).
//!
//! # Method
//!
//! RANSAC over 2-point samples ([`SplitMix64`](crate::rng::SplitMix64), the caller's seed; an inlier
//! has reprojection error ≤ `threshold_px`) — every pair, in order, when
//! there are no more pairs than `max_iterations` (up to about 100 pooled
//! pairs at the default budget: the best consensus of all, whatever the
//! pairs' order), else the sample budget as in [`crate::geometry::pnp`]
//! ([`crate::geometry::pnp::DEFAULT_MIN_ITERATIONS`]) — least squares on the inliers,
//! inliers recomputed and refitted while they change (at most
//! [`crate::geometry::pnp::MAX_INLIER_REFINEMENTS`] times). Covariance of `(Cₑ, Cₙ)`
//! by first-order propagation of `σ²(AᵀA)⁻¹` through `C = −β/α`, with
//! `σ² = SSR / (2n − 4)`. The trust checks are those of the general solver
//! that apply: inlier count, collinear or tiny inlier sets, RMSE, position
//! uncertainty.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in `pnp`: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod prior;
mod search;
mod similarity;
mod solution;

pub use prior::{axis_difference_deg, NadirPrior};

use crate::geometry::pnp::{
    check_correspondence_count, Correspondence, PnpOutcome, PnpParams, PnpRejection,
    MAX_INLIER_REFINEMENTS,
};
use crate::imagery::camera::Camera;
use crate::{Error, Result};

use search::search;
use similarity::{fit, prepare, Problem, Similarity};
use solution::{solution, trust_check};

/// Correspondences in a minimal sample of the nadir solver.
pub const NADIR_SAMPLE_SIZE: usize = 2;

/// Solves the pose of a nadir camera from 2-D ↔ ground correspondences.
///
/// Same contract as [`crate::geometry::pnp::solve_planar_pnp`] (frames, pixel
/// convention, thresholds in pixels of `camera`, `Err` only for invalid
/// input, weak evidence as [`PnpOutcome::Untrusted`]); the solution's tilt is
/// 0 by assumption, `lm_max_iterations` is not used, and the world points
/// must lie on a horizontal plane (their mean height is the plane's).
///
/// RANSAC samples whose similarity contradicts `prior` are not scored
/// ([`NadirPrior`]); the final least-squares pose is not clamped to it.
///
/// # Errors
///
/// [`Error::BadInput`] for an invalid `camera`, `params` or `prior` or a
/// non-finite coordinate; [`Error::LimitExceeded`](crate::Error) for more
/// than [`MAX_CORRESPONDENCES`](crate::geometry::pnp::MAX_CORRESPONDENCES)
/// correspondences.
pub fn solve_nadir_pnp(
    correspondences: &[Correspondence],
    camera: &Camera,
    params: &PnpParams,
    prior: &NadirPrior,
) -> Result<PnpOutcome> {
    check_input(correspondences, camera, params, prior)?;
    let untrusted = |rejection| Ok(PnpOutcome::Untrusted { rejection, best: None });
    let needed = params.min_inliers.max(NADIR_SAMPLE_SIZE + 1);
    let n = correspondences.len();
    if n < needed {
        return untrusted(PnpRejection::TooFewCorrespondences { needed, got: n });
    }
    let problem = prepare(correspondences, camera)?;

    let thr2 = params.threshold_px * params.threshold_px;
    let found = search(&problem, params, prior, thr2);
    let Some(best) = found.best else {
        if found.out_of_range > 0 {
            return untrusted(PnpRejection::NoHypothesisFitsPrior);
        }
        return untrusted(PnpRejection::Degenerate {
            reason: "no sample had two distinct ground points".into(),
        });
    };
    let inliers = problem.inliers(&best, thr2);
    let Some(s) = refit(&problem, &inliers, thr2) else {
        return untrusted(PnpRejection::TooFewInliers { needed, got: inliers.len() });
    };
    let inliers = problem.inliers(&s, thr2);
    let Some(solution) = solution(&problem, &s, &inliers, found.iterations) else {
        return untrusted(PnpRejection::Degenerate {
            reason: "the normal matrix of the fit is singular".into(),
        });
    };
    let rejection = trust_check(&problem, &solution, params, needed);
    Ok(match rejection {
        None => PnpOutcome::Solved(solution),
        Some(rejection) => PnpOutcome::Untrusted { rejection, best: Some(solution) },
    })
}

/// The input checks of [`solve_nadir_pnp`] that are errors.
fn check_input(
    correspondences: &[Correspondence],
    camera: &Camera,
    params: &PnpParams,
    prior: &NadirPrior,
) -> Result<()> {
    camera.validate()?;
    params.validate()?;
    check_correspondence_count(correspondences)?;
    if !(params.threshold_px > 0.0 && params.threshold_px.is_finite() && params.max_rmse_px > 0.0) {
        return Err(Error::bad_input("PnP parameters", "thresholds must be positive and finite"));
    }
    prior.check()
}

/// Least squares on the best hypothesis' `inliers`, then inliers recomputed
/// and refitted while they change (at most [`MAX_INLIER_REFINEMENTS`]
/// times); `None` when the first fit fails.
fn refit(problem: &Problem, inliers: &[usize], thr2: f64) -> Option<Similarity> {
    let mut inliers = inliers.to_vec();
    let mut s = fit(problem, &inliers)?;
    for _ in 0..MAX_INLIER_REFINEMENTS {
        let next = problem.inliers(&s, thr2);
        if next == inliers {
            break;
        }
        match fit(problem, &next) {
            Some(t) => {
                s = t;
                inliers = next;
            }
            None => break,
        }
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::pnp::{PnpSolution, Pose};
    use crate::rng::SplitMix64;
    use nalgebra::Matrix3;

    /// A nadir camera `h` metres above `(e, n)` with heading `psi_deg`, and
    /// the correspondences of a grid of ground points it sees.
    fn scene(e: f64, n: f64, h: f64, psi_deg: f64) -> (Camera, Pose, Vec<Correspondence>) {
        let camera = Camera::from_hfov(1000, 750, 70.0).unwrap();
        let psi = psi_deg.to_radians();
        let (c, s) = (psi.cos(), psi.sin());
        let r = Matrix3::new(c, -s, 0.0, -s, -c, 0.0, 0.0, 0.0, -1.0);
        let pose = Pose::from_centre(r, [e, n, h]);
        let mut out = Vec::new();
        for i in 0..12 {
            for j in 0..9 {
                let w = [e - 30.0 + 5.0 * i as f64, n - 22.0 + 5.0 * j as f64, 0.0];
                if let Some(px) = pose.project(&camera, w) {
                    if px[0] >= 0.0 && px[1] >= 0.0 && px[0] < 1000.0 && px[1] < 750.0 {
                        out.push(Correspondence { image_px: px, world_m: w });
                    }
                }
            }
        }
        (camera, pose, out)
    }

    #[test]
    fn recovers_an_exact_nadir_pose_with_outliers() {
        for psi in [0.0, 37.0, 135.0, 300.0] {
            let (camera, truth, mut pts) = scene(12.0, -7.0, 45.0, psi);
            let n = pts.len();
            for k in (0..n).step_by(4) {
                pts[k].world_m[0] += 17.0 + k as f64;
            }
            let out = solve_nadir_pnp(&pts, &camera, &PnpParams::default(), &NadirPrior::default())
                .unwrap();
            let PnpOutcome::Solved(s) = out else { panic!("psi {psi}: {out:?}") };
            let want = truth.centre();
            for k in 0..3 {
                assert!(
                    (s.centre_m[k] - want[k]).abs() < 1e-6,
                    "psi {psi}: {:?} vs {want:?}",
                    s.centre_m
                );
            }
            let dh = (s.heading_deg - psi + 540.0) % 360.0 - 180.0;
            assert!(dh.abs() < 1e-6, "heading {} vs {psi}", s.heading_deg);
            assert!((s.rotation_matches(&truth)) < 1e-9);
            assert_eq!(s.inliers.len(), n - n.div_ceil(4));
            assert!(s.rmse_px < 1e-6 && s.position_std_m() < 1e-6);
        }
    }

    #[test]
    fn few_pairs_are_searched_exhaustively_and_many_by_the_whole_budget() {
        let (camera, _, mut pts) = scene(12.0, -7.0, 45.0, 37.0);
        pts.truncate(60);
        for k in (0..pts.len()).step_by(3) {
            pts[k].image_px[0] += 40.0 + k as f64;
        }
        let params = PnpParams::default();
        let solve = |pts: &[Correspondence], p: &PnpParams| match solve_nadir_pnp(
            pts,
            &camera,
            p,
            &NadirPrior::default(),
        )
        .unwrap()
        {
            PnpOutcome::Solved(s) => s,
            other => panic!("{other:?}"),
        };
        let s = solve(&pts, &params);
        assert_eq!(s.iterations as usize, 60 * 59 / 2, "every pair once");
        // Every pair is tried whatever their order: the same inliers and pose.
        let mut reversed = pts.clone();
        reversed.reverse();
        let r = solve(&reversed, &params);
        assert_eq!(r.inliers.len(), s.inliers.len());
        assert!((0..3).all(|k| (r.centre_m[k] - s.centre_m[k]).abs() < 1e-9));
        // More pairs than the budget: the whole budget, unless the adaptive stop is allowed.
        let few = PnpParams { max_iterations: 500, ..params };
        assert_eq!(solve(&pts, &few).iterations, 500);
        let adaptive = PnpParams { min_iterations: 0, ..few };
        assert!(solve(&pts, &adaptive).iterations < 100);
    }

    #[test]
    fn pixel_noise_gives_a_covariance_that_matches_the_scatter() {
        let (camera, truth, pts) = scene(0.0, 0.0, 40.0, 20.0);
        let mut rng = SplitMix64::new(5);
        let mut errs = Vec::new();
        let mut stds = Vec::new();
        for _ in 0..200 {
            let noisy: Vec<Correspondence> = pts
                .iter()
                .map(|c| {
                    let (u, v) = (rng.next_f64() - 0.5, rng.next_f64() - 0.5);
                    // Uniform noise of ±1.73 px has a 1 px standard deviation.
                    Correspondence {
                        image_px: [c.image_px[0] + 3.46 * u, c.image_px[1] + 3.46 * v],
                        ..*c
                    }
                })
                .collect();
            let out =
                solve_nadir_pnp(&noisy, &camera, &PnpParams::default(), &NadirPrior::default())
                    .unwrap();
            let PnpOutcome::Solved(s) = out else { panic!("{out:?}") };
            errs.push(s.centre_m[0] - truth.centre()[0]);
            stds.push(s.covariance_en_m2[0][0].sqrt());
        }
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
        let mean_std = stds.iter().sum::<f64>() / stds.len() as f64;
        assert!((rms / mean_std - 1.0).abs() < 0.3, "scatter {rms} m vs predicted σ {mean_std} m");
    }

    #[test]
    fn a_shared_error_in_part_of_the_photo_is_covered_by_the_jackknife_only() {
        // The ground under the left third of the photo registered 0.5 m off (a
        // misplaced tile), with 1 px noise: the pose moves, and only the region
        // jackknife's covariance is as large as that move.
        let (camera, truth, mut pts) = scene(0.0, 0.0, 40.0, 20.0);
        let mut rng = SplitMix64::new(9);
        for c in &mut pts {
            c.image_px[0] += 3.46 * (rng.next_f64() - 0.5);
            c.image_px[1] += 3.46 * (rng.next_f64() - 0.5);
            if c.image_px[0] < 333.0 {
                c.world_m[0] += 0.5;
            }
        }
        let out =
            solve_nadir_pnp(&pts, &camera, &PnpParams::default(), &NadirPrior::default()).unwrap();
        let PnpOutcome::Solved(s) = out else { panic!("{out:?}") };
        let err = (s.centre_m[0] - truth.centre()[0]).hypot(s.centre_m[1] - truth.centre()[1]);
        let sigma = |c: [[f64; 2]; 2]| (c[0][0] + c[1][1]).sqrt();
        let first = sigma(s.covariance_en_m2);
        let jack = sigma(s.jackknife_covariance_en_m2.unwrap());
        assert!(err > 2.45 * first, "error {err} m, first-order σ {first} m");
        assert!(err < 2.45 * jack, "error {err} m, jackknife σ {jack} m");
    }

    #[test]
    fn too_few_points_and_bad_input() {
        let (camera, _, pts) = scene(0.0, 0.0, 40.0, 0.0);
        let out =
            solve_nadir_pnp(&pts[..3], &camera, &PnpParams::default(), &NadirPrior::default())
                .unwrap();
        assert!(matches!(
            out,
            PnpOutcome::Untrusted { rejection: PnpRejection::TooFewCorrespondences { .. }, .. }
        ));
        let mut bad = pts.clone();
        bad[0].world_m[1] = f64::NAN;
        assert_eq!(
            solve_nadir_pnp(&bad, &camera, &PnpParams::default(), &NadirPrior::default())
                .unwrap_err()
                .kind(),
            crate::ErrorKind::BadInput
        );
        // All ground points in one spot: no sample has two distinct points.
        let same: Vec<Correspondence> =
            pts.iter().map(|c| Correspondence { world_m: [1.0, 2.0, 0.0], ..*c }).collect();
        let out =
            solve_nadir_pnp(&same, &camera, &PnpParams::default(), &NadirPrior::default()).unwrap();
        assert!(out.solved().is_none(), "{out:?}");
    }

    /// 15 correspondences of the true pose (40 m, heading 30°) mixed with
    /// the 30+ of another consistent pose `(h, psi)` over other ground.
    fn two_consensus(h: f64, psi: f64) -> (Camera, Pose, Vec<Correspondence>) {
        let (camera, truth, a) = scene(0.0, 0.0, 40.0, 30.0);
        let (_, _, b) = scene(300.0, 0.0, h, psi);
        assert!(b.len() >= 30);
        let mut pts: Vec<Correspondence> =
            a.iter().step_by(a.len() / 15).take(15).copied().collect();
        pts.extend(b);
        (camera, truth, pts)
    }

    #[test]
    fn the_prior_picks_the_consensus_that_agrees_with_it() {
        let params = PnpParams::default();
        for (h, psi, prior) in [
            (80.0, 30.0, NadirPrior { height_range_m: Some([26.0, 54.0]), heading_axis_deg: None }),
            (
                40.0,
                100.0,
                NadirPrior { height_range_m: None, heading_axis_deg: Some((210.0, 15.0)) },
            ),
        ] {
            let (camera, truth, pts) = two_consensus(h, psi);
            let without = solve_nadir_pnp(&pts, &camera, &params, &NadirPrior::default()).unwrap();
            let s = without.solved().expect("the larger consensus is a valid pose");
            assert!((s.centre_m[0] - 300.0).abs() < 1e-6 && (s.centre_m[2] - h).abs() < 1e-6);
            let with = solve_nadir_pnp(&pts, &camera, &params, &prior).unwrap();
            let s = with.solved().unwrap_or_else(|| panic!("{with:?}"));
            for k in 0..3 {
                assert!((s.centre_m[k] - truth.centre()[k]).abs() < 1e-6, "{:?}", s.centre_m);
            }
            assert_eq!(s.inliers.len(), 15);
        }
    }

    #[test]
    fn no_hypothesis_in_the_prior_and_bad_priors() {
        let (camera, _, pts) = scene(0.0, 0.0, 40.0, 30.0);
        let params = PnpParams::default();
        let far = NadirPrior { height_range_m: Some([100.0, 120.0]), heading_axis_deg: None };
        let out = solve_nadir_pnp(&pts, &camera, &params, &far).unwrap();
        assert!(
            matches!(
                out,
                PnpOutcome::Untrusted { rejection: PnpRejection::NoHypothesisFitsPrior, .. }
            ),
            "{out:?}"
        );
        for bad in [
            NadirPrior { height_range_m: Some([50.0, 40.0]), heading_axis_deg: None },
            NadirPrior { height_range_m: Some([-1.0, f64::INFINITY]), heading_axis_deg: None },
            NadirPrior { height_range_m: None, heading_axis_deg: Some((f64::NAN, 10.0)) },
            NadirPrior { height_range_m: None, heading_axis_deg: Some((0.0, 91.0)) },
        ] {
            let err = solve_nadir_pnp(&pts, &camera, &params, &bad).unwrap_err();
            assert_eq!(err.kind(), crate::ErrorKind::BadInput, "{bad:?}");
        }
    }

    impl PnpSolution {
        fn rotation_matches(&self, truth: &Pose) -> f64 {
            (self.pose.rotation - truth.rotation).abs().max()
        }
    }
}

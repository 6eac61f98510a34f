//! The trust checks that turn a fix into [`PnpOutcome::Untrusted`](super::PnpOutcome::Untrusted).

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in the parent
// module: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::geometry::linalg::principal_stds;
use crate::imagery::camera::Camera;

use super::outcome::{PnpRejection, PnpSolution};
use super::params::{PnpParams, MAX_RELIEF_RATIO, MIN_IMAGE_SPREAD, MIN_WORLD_ASPECT};
use super::problem::Problem;
use super::refine::LmFit;

/// The checks on all the world points before RANSAC: not all in one spot,
/// planar ([`MAX_RELIEF_RATIO`]), not nearly collinear ([`MIN_WORLD_ASPECT`]).
pub(super) fn scene_shape_check(problem: &Problem) -> Option<PnpRejection> {
    let en: Vec<[f64; 2]> = problem.world.iter().map(|p| [p.x, p.y]).collect();
    let (spread_major, spread_minor) = principal_stds(&en);
    let spread = (spread_major * spread_major + spread_minor * spread_minor).sqrt();
    let relief = problem.world.iter().fold(0.0f64, |m, p| m.max(p.z.abs()));
    if !(spread > 0.0) {
        return Some(PnpRejection::Degenerate { reason: "all world points coincide".into() });
    }
    if relief > MAX_RELIEF_RATIO * spread {
        return Some(PnpRejection::NotPlanar { relief_m: relief, spread_m: spread });
    }
    if spread_minor < MIN_WORLD_ASPECT * spread_major {
        return Some(PnpRejection::Degenerate {
            reason: format!(
                "world points are nearly collinear (principal spreads {spread_major:.3} m and {spread_minor:.3} m)"
            ),
        });
    }
    None
}

pub(super) fn trust_check(
    problem: &Problem,
    fit: &LmFit,
    solution: &PnpSolution,
    params: &PnpParams,
    needed: usize,
) -> Option<PnpRejection> {
    let got = fit.inliers.len();
    if got < needed {
        return Some(PnpRejection::TooFewInliers { needed, got });
    }
    if !(fit.pose.c.z > 0.0) {
        return Some(PnpRejection::BelowGround { height_m: fit.pose.c.z });
    }
    let en: Vec<[f64; 2]> =
        fit.inliers.iter().map(|&i| [problem.world[i].x, problem.world[i].y]).collect();
    let px: Vec<[f64; 2]> = fit.inliers.iter().map(|&i| problem.px[i]).collect();
    let covariance_ok = fit.jtj.cholesky().is_some();
    inlier_quality_check(&en, &px, problem.camera, solution, params, covariance_ok)
}

/// The trust checks every planar solver shares, on its inliers' world
/// `(east, north)` and pixels: not collinear, not a tiny image patch, RMSE,
/// position uncertainty (`covariance_ok = false` counts as too uncertain).
pub(crate) fn inlier_quality_check(
    en: &[[f64; 2]],
    px: &[[f64; 2]],
    camera: &Camera,
    solution: &PnpSolution,
    params: &PnpParams,
    covariance_ok: bool,
) -> Option<PnpRejection> {
    let (major, minor) = principal_stds(en);
    if !(minor >= MIN_WORLD_ASPECT * major) {
        return Some(PnpRejection::Degenerate {
            reason: format!("inlier world points are nearly collinear (principal spreads {major:.3} m and {minor:.3} m)"),
        });
    }
    let (image_major, _) = principal_stds(px);
    let short_side = camera.width.min(camera.height) as f64;
    if !(image_major >= MIN_IMAGE_SPREAD * short_side) {
        return Some(PnpRejection::Degenerate {
            reason: format!(
                "inliers cover a tiny image patch (spread {image_major:.1} px, image side {short_side} px)"
            ),
        });
    }
    if !(solution.rmse_px <= params.max_rmse_px) {
        return Some(PnpRejection::HighRmse {
            rmse_px: solution.rmse_px,
            max_px: params.max_rmse_px,
        });
    }
    let std_m = solution.position_std_m();
    if !covariance_ok || !(std_m <= params.max_position_std_m) {
        return Some(PnpRejection::Uncertain { std_m, max_m: params.max_position_std_m });
    }
    None
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::geometry::pnp::test_support::*;
    use crate::geometry::pnp::*;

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
}

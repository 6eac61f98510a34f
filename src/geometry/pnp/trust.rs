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

//! The trust checks a pooled pose must pass before it is reported: enough
//! PnP inliers, a height and heading that agree with what the photo
//! recorded, and [`MIN_CONFIRMING_TILES`] tiles that confirm it on their own.

use crate::geometry::pnp::nadir::axis_difference_deg;
use crate::pipeline::position::{EstimateStatus, PositionEstimate};

use super::places::Support;

/// A reranked candidate needs at least this many RANSAC inliers to take part
/// in the pose: fewer are what random matches give an affine RANSAC.
pub const MIN_CANDIDATE_INLIERS: usize = 8;

/// A pose needs at least this many PnP inliers to be reported as localized
/// (the PnP solver itself needs 6; a pooled RANSAC over spurious matches
/// reaches 6 too often — measured on Brighton with a weak model: one photo
/// "localized" 34 m off with 6 inliers).
pub const MIN_POSE_INLIERS: usize = 12;

/// When the photo records its height above the take-off point, the PnP
/// height may differ from it by at most this fraction ...
pub const MAX_HEIGHT_DISAGREEMENT: f64 = 0.35;

/// ... or this many metres, whichever is larger (take-off point vs ground
/// under the photo, barometer drift).
pub const MIN_HEIGHT_TOLERANCE_M: f64 = 8.0;

/// Largest angle (degrees) between a fix's heading and the axis of the
/// photo's recorded yaw: the network matches views within about ±10° of
/// the truth (ship_v8 trained its rotations there) and DJI compass/gimbal
/// yaw is good to a few degrees, apart from the known 180° flips the axis
/// allows. A consensus that needs a larger turn than the view it came from
/// was rotated by is not one the network can have produced.
pub const HEADING_PRIOR_TOLERANCE_DEG: f64 = 15.0;

/// A fix needs at least this many reranked tiles that each confirm its pose
/// on their own: the pose reprojects, within its PnP threshold, at least as
/// many of the tile's RANSAC inliers as a tile needs to take part at all
/// ([`MIN_CANDIDATE_INLIERS`]), and at least half of them. Bundles are cut
/// with half overlap ([`crate::region::tiling::DEFAULT_TILE_OVERLAP`]), so the
/// ground a photo shows is in two or more tiles, each with its own keypoints
/// and its own RANSAC; a consensus that only one tile produces is what
/// chance matches or repeated structure give. Measured: every wrong fix our
/// photos produced under any rerank setting (the aero-vloc query 178–263 m
/// off in its own suburb, the same query "found" in a Brighton-only bundle,
/// a Brighton photo placed in the aero-vloc map) had one confirming tile;
/// right fixes had 2–9, the second best with 12–33 agreeing inliers. The
/// agreeing-inlier floor matters: without the pose prior one Brighton photo
/// was placed in the Turku map on 12 inliers, "confirmed" by the half-
/// overlapping neighbour tile with 6 of its 9 inliers — the same chance
/// matches on the shared ground. Set it to 1 for a bundle of non-overlapping
/// tiles.
pub const MIN_CONFIRMING_TILES: usize = 2;

/// A tile whose RANSAC consensus mostly contradicts a fix is a competing
/// hypothesis of where the photo was taken, rather than the chance
/// consensus every rerank also produces, when it has at least this fraction
/// of the inliers of the strongest tile that agrees with the fix
/// (the covariance then spans it). Measured on the Brighton photos against the
/// default bundle: where the photo lies well inside the map, the strongest
/// contradicting tile has 16–42 % of the agreeing tile's inliers (19–24
/// inliers, the chance level of 50 tiles × the rotations tried); the photos
/// at the map's edge, and every fix more than 5 m off that any evaluated
/// setting produced, have a contradicting tile at 70–100 %.
pub const COMPETING_INLIER_FRACTION: f64 = 0.5;

/// Camera heights, `[lowest, highest]` metres above the ground, that agree
/// with a recorded height above take-off `alt_m`: within
/// [`MAX_HEIGHT_DISAGREEMENT`] of it (at least [`MIN_HEIGHT_TOLERANCE_M`]).
pub fn plausible_heights_m(alt_m: f64) -> [f64; 2] {
    let tol = (MAX_HEIGHT_DISAGREEMENT * alt_m).max(MIN_HEIGHT_TOLERANCE_M);
    [(alt_m - tol).max(0.0), alt_m + tol]
}

/// Demotes a localized `fix` whose height is outside the
/// [`plausible_heights_m`] of the photo's recorded height above take-off
/// (`recorded`, metres).
pub(super) fn check_height(fix: &mut PositionEstimate, recorded: Option<f64>) {
    if let (EstimateStatus::Localized, Some(h), Some(alt)) = (fix.status, fix.height_m, recorded) {
        let [lo, hi] = plausible_heights_m(alt);
        if !(lo..=hi).contains(&h) {
            demote(
                fix,
                format!(
                    "its height {h:.0} m disagrees with the photo's recorded {alt:.0} m above \
                     take-off (if the ground here lies above or below the take-off point, turn \
                     the height veto off)"
                ),
            );
        }
    }
}

/// Demotes a localized `fix` whose heading is further than the tolerance of
/// `axis = (axis_deg, tolerance_deg)` from the recorded yaw axis.
pub(super) fn check_heading(fix: &mut PositionEstimate, axis: Option<(f64, f64)>) {
    if let (EstimateStatus::Localized, Some(h), Some((a, tol))) =
        (fix.status, fix.heading_deg, axis)
    {
        let d = axis_difference_deg(h, a);
        if d > tol {
            demote(
                fix,
                format!(
                    "its heading {h:.0}° is {d:.0}° from the photo's recorded yaw axis {a:.0}°"
                ),
            );
        }
    }
}

/// Demotes a localized `fix` that fewer than `needed` reranked tiles confirm
/// (`confirming`, see [`MIN_CONFIRMING_TILES`]).
pub(super) fn check_confirmation(fix: &mut PositionEstimate, confirming: usize, needed: usize) {
    if fix.status == EstimateStatus::Localized && confirming < needed {
        demote(
            fix,
            format!(
                "too few reference tiles confirm it: needed {needed}, got {confirming} \
                 (one tile alone can agree by chance or by repeated structure)"
            ),
        );
    }
}

/// Widens a localized `fix`'s covariance by the competing hypotheses in
/// `support` ([`COMPETING_INLIER_FRACTION`]): each is a place the photo
/// may be instead, weighted by its inliers against the strongest agreeing
/// tile's, and the covariance gains their second moment about the fix,
/// `Σ wᵢ dᵢ dᵢᵀ` with `wᵢ = nᵢ / (n₀ + Σ nⱼ)`. The fix stays where its pose
/// puts it; its ellipse now spans the places the evidence cannot rule out.
/// Returns how many competing tiles widened it.
pub(super) fn widen_for_competitors(fix: &mut PositionEstimate, support: &Support) -> usize {
    if fix.status != EstimateStatus::Localized {
        return 0;
    }
    let Some(cov) = fix.covariance_en_m2.as_mut() else { return 0 };
    let n0 = support.strongest_agreeing as f64;
    let floor = COMPETING_INLIER_FRACTION * n0;
    let strong: Vec<&(usize, [f64; 2])> =
        support.competing.iter().filter(|(n, _)| *n as f64 >= floor).collect();
    let total = n0 + strong.iter().map(|(n, _)| *n as f64).sum::<f64>();
    let count = strong.len();
    for (n, d) in strong {
        let w = *n as f64 / total;
        for (a, row) in cov.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate() {
                *v += w * d[a] * d[b];
            }
        }
    }
    count
}

/// `fix` made a fallback without a position, because its pose is not
/// trustworthy (`why`: it contradicts the photo's metadata or lacks
/// confirmation).
pub(super) fn demote(fix: &mut PositionEstimate, why: String) {
    fix.status = EstimateStatus::Fallback;
    fix.solved = None;
    fix.lat_deg = None;
    fix.lon_deg = None;
    fix.reason = Some(format!("the camera pose is not trustworthy: {why}"));
}

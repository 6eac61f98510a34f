//! What a solve returns: a trusted solution, or why there is none.

use crate::geometry::linalg::sym2_eigen;

use super::pose::Pose;

/// A refined camera pose with its quality figures.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PnpSolution {
    /// World → camera pose in the caller's world frame.
    pub pose: Pose,
    /// Camera centre (east, north, up) in metres, in the caller's world
    /// frame: `up` is the height above the frame's `z = 0` plane.
    pub centre_m: [f64; 3],
    /// [`Pose::heading_deg`]: image-up / optical-axis azimuth, degrees
    /// clockwise from north, `[0, 360)`.
    pub heading_deg: f64,
    /// [`Pose::tilt_deg`]: optical axis from nadir, degrees.
    pub tilt_deg: f64,
    /// Indices into the input of the correspondences LM was fitted on,
    /// ascending.
    pub inliers: Vec<usize>,
    /// RMS reprojection error of the inliers, pixels: `sqrt(SSR / n)` with
    /// SSR the sum of squared pixel residual norms.
    pub rmse_px: f64,
    /// Covariance (m²) of the centre's (east, north), `σ²(JᵀJ)⁻¹` with
    /// `σ² = SSR / (2n − 6)`; first order, assumes i.i.d. pixel noise.
    pub covariance_en_m2: [[f64; 2]; 2],
    /// Delete-one-group jackknife covariance (m²) of the centre's (east,
    /// north): the inliers grouped by the [`JACKKNIFE_GRID`](super::JACKKNIFE_GRID)² photo cells
    /// their keypoints lie in, the pose re-fitted without each group
    /// ([`jackknife_covariance`](super::jackknife_covariance)). Errors that are shared within a part of
    /// the photo — matches on buildings off the ground plane, an
    /// uncorrected lens, a tile registered a little off — move the pose
    /// when that part is left out, which the first-order covariance, built
    /// on independent pixel noise, does not see. `None` with fewer than
    /// [`JACKKNIFE_MIN_GROUPS`](super::JACKKNIFE_MIN_GROUPS) cells holding inliers.
    pub jackknife_covariance_en_m2: Option<[[f64; 2]; 2]>,
    /// RANSAC samples drawn (degenerate ones included).
    pub iterations: u32,
}

impl PnpSolution {
    /// Standard deviation in metres of the centre along its least certain
    /// horizontal direction (√ of the largest eigenvalue of
    /// [`PnpSolution::covariance_en_m2`]).
    pub fn position_std_m(&self) -> f64 {
        let [[a, b], [_, d]] = self.covariance_en_m2;
        sym2_eigen(a, b, d).0.max(0.0).sqrt()
    }
}

/// Why a PnP solve is not trusted.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PnpRejection {
    /// Fewer correspondences than `min_inliers` (or the minimal sample).
    TooFewCorrespondences { needed: usize, got: usize },
    /// World heights vary by `relief_m` against a horizontal spread of
    /// `spread_m` (> [`MAX_RELIEF_RATIO`](super::MAX_RELIEF_RATIO)); general 3-D is not supported.
    NotPlanar { relief_m: f64, spread_m: f64 },
    /// The geometry cannot determine a pose (collinear points, a tiny patch,
    /// no valid sample, a singular normal matrix).
    Degenerate { reason: String },
    /// No hypothesis had its sample in front of the camera with the camera
    /// above the plane (for example mirrored world coordinates).
    BehindCamera,
    /// Every RANSAC hypothesis contradicted the recorded height or heading
    /// ([`crate::geometry::pnp::nadir::NadirPrior`]).
    NoHypothesisFitsPrior,
    /// The best pose has fewer inliers than `min_inliers`.
    TooFewInliers { needed: usize, got: usize },
    /// The refined camera centre is not above the points' plane.
    BelowGround { height_m: f64 },
    /// The inliers' RMS reprojection error exceeds `max_rmse_px`.
    HighRmse { rmse_px: f64, max_px: f64 },
    /// The centre's horizontal standard deviation exceeds `max_position_std_m`.
    Uncertain { std_m: f64, max_m: f64 },
}

impl std::fmt::Display for PnpRejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PnpRejection::TooFewCorrespondences { needed, got } => {
                write!(f, "too few correspondences: needed {needed}, got {got}")
            }
            PnpRejection::NotPlanar { relief_m, spread_m } => write!(
                f,
                "world points are not planar: heights vary by {relief_m:.2} m over a {spread_m:.2} m spread"
            ),
            PnpRejection::Degenerate { reason } => write!(f, "degenerate geometry: {reason}"),
            PnpRejection::BehindCamera => {
                f.write_str("no pose puts the points in front of a camera above the ground")
            }
            PnpRejection::NoHypothesisFitsPrior => {
                f.write_str("no pose hypothesis agrees with the recorded height and heading")
            }
            PnpRejection::TooFewInliers { needed, got } => {
                write!(f, "too few inliers: needed {needed}, got {got}")
            }
            PnpRejection::BelowGround { height_m } => {
                write!(f, "camera centre is {height_m:.2} m above the ground plane, not above it")
            }
            PnpRejection::HighRmse { rmse_px, max_px } => {
                let (v, m) = distinct_decimals(*rmse_px, *max_px);
                write!(f, "inlier RMSE {v} px exceeds {m} px")
            }
            PnpRejection::Uncertain { std_m, max_m } => {
                let (v, m) = distinct_decimals(*std_m, *max_m);
                write!(f, "position standard deviation {v} m exceeds {m} m")
            }
        }
    }
}

/// `value` and the `limit` it exceeds with two decimals, or as many more
/// (up to six) as it takes for them not to read the same.
fn distinct_decimals(value: f64, limit: f64) -> (String, String) {
    for d in 2..6 {
        let (v, m) = (format!("{value:.d$}"), format!("{limit:.d$}"));
        if v != m {
            return (v, m);
        }
    }
    (format!("{value:.6}"), format!("{limit:.6}"))
}

/// Result of [`solve_planar_pnp`](super::solve_planar_pnp).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum PnpOutcome {
    /// A fix that passed every trust check.
    Solved(PnpSolution),
    /// No trusted fix; `best` is the refined pose when one was computed, for
    /// diagnostics only.
    Untrusted { rejection: PnpRejection, best: Option<PnpSolution> },
}

impl PnpOutcome {
    /// The trusted solution, if any.
    pub fn solved(&self) -> Option<&PnpSolution> {
        match self {
            PnpOutcome::Solved(s) => Some(s),
            PnpOutcome::Untrusted { .. } => None,
        }
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::geometry::pnp::test_support::*;
    use crate::geometry::pnp::*;

    #[test]
    fn a_rejection_never_reads_as_a_value_exceeding_itself() {
        let r = PnpRejection::HighRmse { rmse_px: 20.5712, max_px: 20.5699 };
        assert_eq!(r.to_string(), "inlier RMSE 20.571 px exceeds 20.570 px");
        let r = PnpRejection::Uncertain { std_m: 30.0, max_m: 25.0 };
        assert_eq!(r.to_string(), "position standard deviation 30.00 m exceeds 25.00 m");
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
}

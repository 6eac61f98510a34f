//! The solver's parameters and their documented defaults and limits.

use crate::{Error, Result};

/// RANSAC inlier threshold on the reprojection error, in pixels of a
/// [`REFERENCE_IMAGE_SIZE_PX`]-sized query (spec §6.3: OpenCV
/// `reprojectionError = 10`). Scale with [`PnpParams::scaled_for_image`].
pub const DEFAULT_REPROJECTION_THRESHOLD_PX: f64 = 10.0;

/// Side in pixels of the square query image the paper's pixel thresholds refer
/// to (spec §6.2, S = 500).
pub const REFERENCE_IMAGE_SIZE_PX: f64 = 500.0;

/// Most RANSAC samples drawn (spec §6.3: `iterationsCount = 5000`).
pub const DEFAULT_MAX_ITERATIONS: u32 = 5000;

/// Samples drawn before the adaptive stopping rule may end RANSAC: by
/// default the whole budget ([`DEFAULT_MAX_ITERATIONS`]).
///
/// The rule (OpenCV's) stops once one all-inlier sample has been drawn with
/// probability `confidence`, which is not the same as having drawn a good
/// one: a sample of four noisy inliers close together gives a poor pose
/// whose consensus is smaller, and which consensus wins then depends on the
/// sample sequence. Measured on the OrthoLoC frame (80 inliers): stopping
/// by the rule gave 5.3 m / 4.0° or 1.7 m / 2.2° from the true pose
/// depending only on the order of the pooled pairs; the whole budget gave
/// 1.9 m / 2.2°, for about 60 ms of scoring natively. Set 0 for OpenCV's
/// behaviour.
pub const DEFAULT_MIN_ITERATIONS: u32 = DEFAULT_MAX_ITERATIONS;

/// RANSAC confidence that at least one all-inlier sample was drawn
/// (spec §6.3: OpenCV's default 0.99).
pub const DEFAULT_CONFIDENCE: f64 = 0.99;

/// Fewest inliers a trusted fix needs (spec §9 row 17: "≥ 4, preferably ≥ 6").
pub const MIN_INLIERS: usize = 6;

/// Correspondences in a minimal sample of the planar solver.
pub const MIN_SAMPLE_SIZE: usize = 4;

/// Largest RMS reprojection error of the inliers, in pixels at
/// [`REFERENCE_IMAGE_SIZE_PX`], for a trusted fix.
///
/// Inliers are within 10 px by construction; residuals spread uniformly over
/// that disc (a fit to noise) have an RMS of 10/√2 ≈ 7.1 px, while a correct
/// fit with Gaussian noise σ has about σ·√2. 6 px thus accepts σ up to about
/// 4 px and rejects fits whose inliers are scattered over the whole threshold.
pub const DEFAULT_MAX_RMSE_PX: f64 = 6.0;

/// Most Levenberg–Marquardt iterations per refinement.
pub const DEFAULT_LM_MAX_ITERATIONS: u32 = 100;

/// Largest standard deviation, in metres, of the camera centre along its
/// worst horizontal direction (from the covariance) for a trusted fix.
///
/// 25 m is half the 50 m recall radius of spec §9 row 20: a fix less certain
/// than that cannot tell neighbouring candidate tiles apart.
pub const DEFAULT_MAX_POSITION_STD_M: f64 = 25.0;

/// Largest height variation of the world points (max |z − mean z|) as a
/// fraction of their horizontal RMS spread; beyond it the scene is not
/// planar and is rejected ([`PnpRejection::NotPlanar`](super::PnpRejection::NotPlanar)).
pub const MAX_RELIEF_RATIO: f64 = 0.1;

/// Smallest `2·area / longest side²` of every triangle of a minimal sample
/// (world E/N and normalized image points alike); flatter samples are nearly
/// collinear and skipped. 0.01 = the third point is off the line by 1 % of
/// the longest side.
pub const MIN_SAMPLE_SHAPE: f64 = 0.01;

/// Smallest ratio of the minor to the major principal standard deviation of
/// the inliers' world (E, N) points; below it they are nearly collinear and
/// the pose is degenerate (a 200 m × 6 m strip is at 0.03).
pub const MIN_WORLD_ASPECT: f64 = 0.03;

/// Smallest major principal standard deviation of the inliers' pixels, as a
/// fraction of the image's shorter side. Points spread uniformly over the
/// image are at about 0.29; 0.02 corresponds to a patch about 7 % of the
/// shorter side across, too small to fix the pose.
pub const MIN_IMAGE_SPREAD: f64 = 0.02;

/// Most correspondences accepted in one solve (10⁵, against the few
/// thousand pooled inliers of 5 candidates): bounds RANSAC's cost at
/// 5000 samples × 2 poses × 10⁵ projections.
pub const MAX_CORRESPONDENCES: usize = 100_000;

/// Largest accepted [`PnpParams::max_iterations`] and
/// [`PnpParams::min_iterations`], RANSAC samples: 200 times the default
/// 5000. Each sample scores every correspondence, so this bounds a solve of
/// a thousand pooled pairs at about 10⁹ projections (seconds); a request of
/// 2³² − 1 would run for days.
pub const MAX_RANSAC_ITERATIONS: u32 = 1_000_000;

/// Largest accepted [`PnpParams::lm_max_iterations`], Levenberg–Marquardt
/// iterations per refinement: 100 times the default 100. LM converges in
/// tens of iterations or not at all; each one is a pass over the inliers.
pub const MAX_LM_ITERATIONS: u32 = 10_000;

/// Most times inliers are recomputed after LM and LM re-run on the new set.
pub const MAX_INLIER_REFINEMENTS: u32 = 3;

/// Parameters of [`solve_planar_pnp`](super::solve_planar_pnp). `Default` gives the spec's values for
/// a 500 × 500 query; fields missing when deserializing take those values.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PnpParams {
    /// Inlier threshold on the reprojection error, pixels (> 0).
    pub threshold_px: f64,
    /// Most RANSAC samples (1 ..= [`MAX_RANSAC_ITERATIONS`]).
    pub max_iterations: u32,
    /// Samples drawn before the adaptive stop may apply
    /// ([`DEFAULT_MIN_ITERATIONS`], ≤ [`MAX_RANSAC_ITERATIONS`]); at most
    /// `max_iterations` are drawn.
    pub min_iterations: u32,
    /// RANSAC confidence, strictly between 0 and 1.
    pub confidence: f64,
    /// Seed of the RANSAC sampler.
    pub seed: u64,
    /// Fewest inliers for a trusted fix (≥ [`MIN_SAMPLE_SIZE`]).
    pub min_inliers: usize,
    /// Largest inlier RMS reprojection error for a trusted fix, pixels (> 0).
    pub max_rmse_px: f64,
    /// Most LM iterations per refinement (0 keeps the RANSAC pose;
    /// ≤ [`MAX_LM_ITERATIONS`]).
    pub lm_max_iterations: u32,
    /// Largest horizontal standard deviation of the centre for a trusted fix,
    /// metres (> 0; `f64::INFINITY` disables the check).
    pub max_position_std_m: f64,
}

impl Default for PnpParams {
    fn default() -> Self {
        PnpParams {
            threshold_px: DEFAULT_REPROJECTION_THRESHOLD_PX,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            min_iterations: DEFAULT_MIN_ITERATIONS,
            confidence: DEFAULT_CONFIDENCE,
            seed: 0,
            min_inliers: MIN_INLIERS,
            max_rmse_px: DEFAULT_MAX_RMSE_PX,
            lm_max_iterations: DEFAULT_LM_MAX_ITERATIONS,
            max_position_std_m: DEFAULT_MAX_POSITION_STD_M,
        }
    }
}

impl PnpParams {
    /// These parameters with the pixel thresholds (`threshold_px`,
    /// `max_rmse_px`) rescaled from a [`REFERENCE_IMAGE_SIZE_PX`] query to
    /// an image of `width × height` pixels.
    ///
    /// The paper's query is the photo's central square resized to 500 px
    /// (spec §6.2, §7.3), so the factor is `min(width, height) / 500`:
    /// 4.5 for a 4000 × 2250 photo (10 px → 45 px).
    pub fn scaled_for_image(&self, width: u32, height: u32) -> PnpParams {
        self.scaled_by(width.min(height).max(1) as f64 / REFERENCE_IMAGE_SIZE_PX)
    }

    /// These parameters with both pixel thresholds multiplied by `f`.
    fn scaled_by(&self, f: f64) -> PnpParams {
        PnpParams {
            threshold_px: self.threshold_px * f,
            max_rmse_px: self.max_rmse_px * f,
            ..*self
        }
    }

    /// [`PnpParams::scaled_for_image`] for keypoints detected in a view that
    /// shows the photo at `1 / photo_px_per_feature_px` of its size: the
    /// factor is the larger of `min(width, height) / 500` and
    /// `photo_px_per_feature_px` (the thresholds stay in pixels of the image
    /// the network saw, as in the paper, and never drop below the photo-size
    /// scaling). A Brighton photo (4000 × 2250) seen at 0.038: 26.1 instead of
    /// 4.5. Non-finite or non-positive factors are ignored.
    pub fn scaled_for_features(
        &self,
        width: u32,
        height: u32,
        photo_px_per_feature_px: f64,
    ) -> PnpParams {
        let by_size = width.min(height).max(1) as f64 / REFERENCE_IMAGE_SIZE_PX;
        let f = if photo_px_per_feature_px.is_finite() && photo_px_per_feature_px > 0.0 {
            photo_px_per_feature_px.max(by_size)
        } else {
            by_size
        };
        PnpParams {
            threshold_px: self.threshold_px * f,
            max_rmse_px: self.max_rmse_px * f,
            ..*self
        }
    }

    /// Checks the ranges documented on each field ([`Error::BadInput`]
    /// naming the field otherwise).
    pub fn validate(&self) -> Result<()> {
        let positive = |what: &str, v: f64| {
            if v > 0.0 && !v.is_nan() {
                Ok(())
            } else {
                Err(Error::bad_input(
                    format!("PnP parameter {what}"),
                    format!("{v} is not positive"),
                ))
            }
        };
        positive("threshold_px", self.threshold_px)?;
        if !self.threshold_px.is_finite() {
            return Err(Error::bad_input("PnP parameter threshold_px", "is not finite"));
        }
        positive("max_rmse_px", self.max_rmse_px)?;
        positive("max_position_std_m", self.max_position_std_m)?;
        if self.max_iterations == 0 {
            return Err(Error::bad_input("PnP parameter max_iterations", "is zero"));
        }
        for (what, v, max) in [
            ("max_iterations", self.max_iterations, MAX_RANSAC_ITERATIONS),
            ("min_iterations", self.min_iterations, MAX_RANSAC_ITERATIONS),
            ("lm_max_iterations", self.lm_max_iterations, MAX_LM_ITERATIONS),
        ] {
            if v > max {
                return Err(Error::bad_input(
                    format!("PnP parameter {what}"),
                    format!("{v} is more than the largest accepted, {max}"),
                ));
            }
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(Error::bad_input(
                "PnP parameter confidence",
                format!("{} is not strictly between 0 and 1", self.confidence),
            ));
        }
        if self.min_inliers < MIN_SAMPLE_SIZE {
            return Err(Error::bad_input(
                "PnP parameter min_inliers",
                format!("{} is below the minimal sample size {MIN_SAMPLE_SIZE}", self.min_inliers),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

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

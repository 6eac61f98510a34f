//! Settings of the position stage.

use crate::geometry::pnp::nadir::NadirPrior;
use crate::geometry::pnp::PnpParams;
use crate::pipeline::rerank::DEFAULT_TOP_N;

/// Settings of the fix stage.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PositionParams {
    /// PnP settings with pixel thresholds for a 500 px query (the paper's
    /// frame); [`PnpParams::scaled_for_image`] adapts them to the photo.
    pub pnp: PnpParams,
    /// How many reranked candidates pool their inliers (paper: 5).
    pub candidates: usize,
    /// Photo pixels per pixel of the image the keypoints were detected in
    /// (the network view), when known. The paper's thresholds are pixels of
    /// the image its network saw; when the network saw the photo smaller than
    /// the paper's 500 px query, keypoints are that much coarser in photo
    /// pixels and the thresholds grow with them
    /// ([`PnpParams::scaled_for_features`]).
    pub photo_px_per_feature_px: Option<f64>,
    /// The pose model: [`PoseModel::Nadir`] for a camera known to look
    /// straight down (a gimbal-stabilized nadir photo). Serialized as the
    /// flag `nadir` (`true` for [`PoseModel::Nadir`]).
    #[serde(rename = "nadir", with = "nadir_flag")]
    pub pose_model: PoseModel,
    /// Ground distance, metres, within which two pooled correspondences of
    /// the same photo keypoint are one observation ([`merge_duplicates`](super::merge_duplicates));
    /// `None` keeps every pair. Overlapping tiles see the same ground, so a
    /// photo keypoint matched in four overlapping tiles would otherwise count
    /// as four inliers, and the trust checks ([`PnpParams::min_inliers`],
    /// the σ bound) would count evidence that is not independent.
    pub merge_radius_m: Option<f64>,
    /// Recorded height and heading the nadir solver's RANSAC hypotheses
    /// must agree with (empty: no prior). Not used by the general solver.
    pub prior: NadirPrior,
    /// The photo's corners (TL, TR, BR, BL) in the camera's pixels, for the
    /// ground footprint; `None` is the image rectangle. A dewarped photo's
    /// corners lie outside it ([`crate::imagery::lens::Lens::ideal_corners`]).
    pub image_corners_px: Option<[[f64; 2]; 4]>,
}

/// How a pose is solved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseModel {
    /// The general 6-DoF planar PnP ([`solve_planar_pnp`](crate::geometry::pnp::solve_planar_pnp)).
    #[default]
    General,
    /// The vertical known, 4 DoF
    /// ([`crate::geometry::pnp::nadir::solve_nadir_pnp`]).
    Nadir,
}

/// [`PoseModel`] as the boolean `nadir` of [`PositionParams`]' serialized form.
mod nadir_flag {
    use super::PoseModel;

    pub fn serialize<S: serde::Serializer>(m: &PoseModel, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bool(*m == PoseModel::Nadir)
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PoseModel, D::Error> {
        let nadir = <bool as serde::Deserialize>::deserialize(d)?;
        Ok(if nadir { PoseModel::Nadir } else { PoseModel::General })
    }
}

impl Default for PositionParams {
    fn default() -> Self {
        PositionParams {
            pnp: PnpParams::default(),
            candidates: DEFAULT_TOP_N,
            photo_px_per_feature_px: None,
            pose_model: PoseModel::General,
            merge_radius_m: None,
            prior: NadirPrior::default(),
            image_corners_px: None,
        }
    }
}

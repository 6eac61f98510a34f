//! From reranked candidates to a position fix: the end of stage 4.
//!
//! The inlier pairs of the top reranked tiles (spec §6.1, §9 row 18) are
//! pooled: each tile keypoint is lifted onto the ground plane `up = 0`
//! through its tile's georeference, in one [`GroundFrame`] centred on one of
//! the pooled tiles (so the solver never sees UTM magnitudes, §9 row 17). One planar PnP
//! ([`crate::geometry::pnp::solve_planar_pnp`]) gives the camera centre, which is converted back to
//! latitude/longitude, and to the top tile's own CRS coordinates. Tiles in a
//! local metric CRS without geographic anchor ([`crate::geo::georef::Crs::LocalMetric`], e.g.
//! the anonymised OrthoLoC data) are solved in their own metres: the fix then
//! has CRS coordinates and a world→camera rotation, but no latitude/longitude.
//!
//! A solve that the PnP trust checks reject is never reported as a fix: the
//! result is [`EstimateStatus::Fallback`] at the top-1 tile's centre, with the
//! reason, so a caller can show "approximately here" without claiming metres.
//! When no candidate has any RANSAC support the photo is
//! [`EstimateStatus::NotLocalized`].
//!
//! * `params.rs`: [`PositionParams`] and the [`PoseModel`].
//! * `estimate.rs`: the answer, [`PositionEstimate`], and how far to trust it.
//! * `frame.rs`: the [`GroundFrame`] the pose is solved in.
//! * `hypothesis.rs`: where a tile on its own puts the photo, against a fix.
//! * `pool.rs`: the pooled, lifted inlier pairs.
//! * `solve.rs`: [`estimate_position`] and [`position_from_correspondences`].

mod estimate;
mod frame;
mod hypothesis;
mod params;
mod pool;
mod solve;

#[cfg(test)]
mod tests;

pub use estimate::{
    CrsPosition, EstimateStatus, GroundCorrespondence, PositionEstimate, SolvedPose,
};
pub use frame::{lift_to_ground, GroundFrame};
pub use hypothesis::MIN_AFFINE_PAIRS;
pub use params::{PoseModel, PositionParams};
pub use pool::{merge_duplicates, pooled_correspondences};
pub use solve::{
    estimate_position, position_from_correspondences, reported_covariance, REFERENCE_PIXEL_STD,
};

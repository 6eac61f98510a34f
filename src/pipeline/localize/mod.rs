//! The whole CurriculumLoc pipeline for one photo against a region bundle:
//! decode → query views (scale and rotation priors) → network → global top-K
//! → rerank (ADF + RANSAC + F_num) → pooled PnP per place → trust checks
//! (the photo's recorded height and yaw, and [`MIN_CONFIRMING_TILES`] tiles
//! that each confirm the pose on their own) → position.
//!
//! * [`Localizer`] (`localizer.rs`): the network and a bundle; the order in
//!   which view sets are tried for one photo.
//! * `run/`: one pass over one view set, a method per stage: the views and
//!   the retrieval (`mod.rs`), the rerank with the photo's score cache
//!   (`rerank.rs`), the pose per place (`pose.rs`), the report (`report.rs`).
//! * `offload.rs`: the network passes and tile reranks a helper computes
//!   ([`OffloadHelper`]), and their byte encodings.
//! * [`LocateOptions`] (`options.rs`): view, prior and trust settings.
//! * [`LocateReport`] (`report.rs`): what a run found, as the CLI's and the
//!   worker's JSON.
//! * `photo.rs`: the photo's camera, lens and recorded metadata;
//!   `levels.rs`: scale levels; `places.rs`: places and tile support;
//!   `trust.rs`: the checks a pose must pass.
//!
//! The library reads no clock: the caller's [`Observer`] supplies the time
//! for the per-stage timings and receives progress (it can cancel by
//! returning an error), so the same code runs natively and in a Web Worker.

mod levels;
mod localizer;
mod observer;
mod offload;
mod options;
mod photo;
mod places;
mod report;
mod run;
mod trust;

#[cfg(test)]
mod tests;

pub use levels::SCALE_LEVEL_TOLERANCE;
pub use localizer::Localizer;
pub use observer::{Observer, Progress, Silent, Stage};
pub use offload::{LoopbackOffload, OffloadHelper};
pub use options::{
    LocateOptions, PriorOptions, RerankPrior, RotationSearch, TrustOptions, ViewOptions,
    DEFAULT_QUERY_KEYPOINTS, DEFAULT_ROTATION_STEPS, DEFAULT_SEED,
};
pub use photo::{
    dji_lens, footprint_short_side_m, is_nadir, relative_altitude_m, relative_altitude_of,
    rotations, scale_prior_m, scale_prior_of, DEWARP_FOCAL_TOLERANCE, MAX_RELATIVE_ALTITUDE_M,
    NADIR_PITCH_TOLERANCE_DEG, NADIR_SOLVER_TOLERANCE_DEG,
};
pub use places::{horizontal_distance_m, DUPLICATE_RADIUS_CELLS, POOL_RADIUS_M};
pub use report::{
    GlobalHit, LocateReport, LocateStatus, PhotoGps, PlaceReport, RivalReport, StageTimings,
    TileMatches, TopCandidate, ViewReport, MAX_REPORTED_MATCHES,
};
pub use trust::{
    plausible_heights_m, COMPETING_INLIER_FRACTION, HEADING_PRIOR_TOLERANCE_DEG,
    MAX_HEIGHT_DISAGREEMENT, MIN_CANDIDATE_INLIERS, MIN_CONFIRMING_TILES, MIN_HEIGHT_TOLERANCE_M,
    MIN_POSE_INLIERS,
};

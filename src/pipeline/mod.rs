//! From a photo to a position: retrieval, reranking, the pooled pose solve,
//! and the metrics that judge it.
//!
//! * [`retrieval`]: exact global top-K over the bundle's tile descriptors.
//! * [`rerank`]: F_dist / F_num reranking of the global candidates.
//! * [`position`]: pooled top-5 inliers lifted to the ground → PnP →
//!   latitude/longitude, or an honest fallback.
//! * [`localize`]: the whole pipeline for one photo, with progress and timings.
//! * [`metrics`]: recall@N and position-error statistics.

pub mod localize;
pub mod metrics;
pub mod position;
pub mod rerank;
pub mod retrieval;

//! # skyloc — CurriculumLoc cross-domain UAV geolocalization
//!
//! Given one UAV photo and a *region bundle* of georeferenced reference tiles,
//! skyloc finds where the drone was: global retrieval (top-50 tiles), local
//! matching with an adaptive distance filter, RANSAC reranking (top-5) and a
//! pooled perspective-n-point solve whose camera centre becomes latitude,
//! longitude and height. The same library runs natively (the `skyloc` CLI) and
//! in a browser Web Worker (`wasm32-unknown-unknown`).
//!
//! ## Module ladder
//!
//! The folders follow the pipeline's stages; each module depends only on modules
//! above it in this list:
//!
//! | module | what it holds |
//! |---|---|
//! | [`error`] | the one error type, partitioned by who is at fault |
//! | `files` | (native only) bounded reads of untrusted files: length checked first, streams stopped at the limit |
//! | [`rng`] | the seeded, platform-independent RNG used by every RANSAC |
//! | [`geo`] | WGS84 ↔ UTM, the local east/north/up frame, georeferences of reference images |
//! | [`imagery`] | the photo (decoding with limits, EXIF, DJI XMP), its camera and lens |
//! | [`features`] | the network (tract), query views, keypoints, one pass → global + local features, matching, ADF |
//! | [`geometry`] | 2-D transforms and their RANSAC; planar PnP (6-DoF and nadir), covariance, trust |
//! | [`region`] | tiling orthophotos, describing reference tiles, the region bundle file |
//! | [`pipeline`] | retrieval → rerank → pooled pose → latitude/longitude, the whole run, metrics |
//! | `wasm` | (wasm32 only) the JavaScript bindings the Web Worker calls |
//!
//! ## Conventions
//!
//! * **Pixels**: continuous coordinates `(x, y)` = (column, row) with `(0, 0)`
//!   at the *centre* of the top-left pixel; the top-left corner of the image is
//!   `(-0.5, -0.5)`.
//! * **World**: a local metric frame (east, north, up) in metres around an
//!   origin in one UTM zone ([`geo::projection::LocalFrame`]); no solver sees raw UTM
//!   magnitudes.
//! * **Camera**: OpenCV's convention — x right, y down, z forward; poses map
//!   world to camera, `x_cam = R · X_world + t`.
//! * **References**: `spec §N` in the docs cites the pipeline's formulas in
//!   `docs/spec.md` (numbered like the reconciled specification of the paper and its code).
//! * **Determinism**: every random choice comes from [`rng::SplitMix64`] with a
//!   caller-given seed; no code path reads a clock, a file or a thread in the
//!   library, so the `wasm32` build computes what the native build does.

pub mod error;
pub mod files;
pub mod parallel;
pub mod rng;

pub mod geo;
pub mod imagery;

pub mod features;
pub mod geometry;

pub mod region;

pub mod pipeline;

#[cfg(target_arch = "wasm32")]
pub mod wasm;

pub use error::{Error, ErrorKind, Result, ResultExt};

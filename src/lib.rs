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
//! Each module depends only on modules above it in this list:
//!
//! | module | what it holds |
//! |---|---|
//! | [`error`] | the one error type, partitioned by who is at fault |
//! | `files` | (native only) bounded reads of untrusted files: length checked first, streams stopped at the limit |
//! | [`rng`] | the seeded, platform-independent RNG used by every RANSAC |
//! | [`geo`] | WGS84 ↔ UTM and the local east/north/up frame solvers work in |
//! | [`georef`] | north-up georeferences of tiles, their file formats, pixel ↔ world |
//! | [`camera`] | pinhole intrinsics, from EXIF or a documented default field of view |
//! | [`lens`] | lens distortion (OpenCV's Brown–Conrady model): raw ↔ ideal pixels of a camera |
//! | [`photo`] | untrusted photo decoding with limits, EXIF orientation, GPS, DJI XMP |
//! | [`inference`] | ONNX models run by tract (one optimized plan per input size) and the exact preprocessing |
//! | [`keypoints`] | hard detection, sub-pixel refinement and descriptors on a dense feature map; soft detection score |
//! | [`views`] | query views: the photo brought to the tiles' scale and a trial rotation, and the crops that cover it |
//! | [`bundle`] | the versioned region bundle file (format v2: indexed, read lazily, checked per block; v1 still opens): tiles, georeferences, precomputed features, images |
//! | [`features`] | one network pass → global descriptor + keypoints of a tile or a query view |
//! | [`matching`] | exact mutual nearest neighbours of L2-normalized descriptors |
//! | [`adf`] | the adaptive distance filter (paper, legacy, off) |
//! | [`transform2d`] | 2-D transform models and their least-squares fits |
//! | [`ransac`] | seeded RANSAC over the 2-D transform models |
//! | [`rerank`] | F_dist / F_num reranking of the global candidates |
//! | [`pnp`] | planar RANSAC PnP + Levenberg–Marquardt, covariance, trust checks |
//! | [`nadir_pnp`] | the same for a camera known to look straight down (4 DoF: a 2-D similarity) |
//! | [`fix`] | pooled top-5 inliers lifted to the ground → PnP → latitude/longitude, or an honest fallback |
//! | [`retrieval`] | exact global top-K over the bundle's tile descriptors |
//! | [`tiling`] | cutting large orthophotos into overlapping reference tiles |
//! | [`reference`](mod@reference) | reference tiles for a bundle: cut, described by the network, map JPEG |
//! | [`localize`] | the whole pipeline for one photo: views → retrieval → rerank → PnP, with progress and timings |
//! | [`metrics`] | recall@N and position-error statistics |
//! | `wasm` | (wasm32 only) the JavaScript bindings the Web Worker calls |
//!
//! ## Conventions
//!
//! * **Pixels**: continuous coordinates `(x, y)` = (column, row) with `(0, 0)`
//!   at the *centre* of the top-left pixel; the top-left corner of the image is
//!   `(-0.5, -0.5)`.
//! * **World**: a local metric frame (east, north, up) in metres around an
//!   origin in one UTM zone ([`geo::LocalFrame`]); no solver sees raw UTM
//!   magnitudes.
//! * **Camera**: OpenCV's convention — x right, y down, z forward; poses map
//!   world to camera, `x_cam = R · X_world + t`.
//! * **Determinism**: every random choice comes from [`rng::SplitMix64`] with a
//!   caller-given seed; no code path reads a clock, a file or a thread in the
//!   library, so the `wasm32` build computes what the native build does.

pub mod adf;
pub mod bundle;
pub mod camera;
pub mod error;
pub mod features;
#[cfg(not(target_arch = "wasm32"))]
pub mod files;
pub mod fix;
pub mod geo;
pub mod georef;
pub mod inference;
pub mod keypoints;
pub mod lens;
pub mod localize;
pub mod matching;
pub mod metrics;
pub mod nadir_pnp;
pub mod photo;
pub mod pnp;
pub mod ransac;
pub mod reference;
pub mod rerank;
pub mod retrieval;
pub mod rng;
pub mod tiling;
pub mod transform2d;
pub mod views;
#[cfg(target_arch = "wasm32")]
pub mod wasm;

pub use error::{Error, ErrorKind, Result, ResultExt};

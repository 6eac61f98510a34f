//! Geometry from correspondences: 2-D transforms between a view and a tile,
//! and the camera pose from points on the ground.
//!
//! * [`transform2d`]: 2-D transform models and their least-squares fits.
//! * [`ransac`]: seeded RANSAC over the 2-D transform models.
//! * [`pnp`]: planar perspective-n-point (general 6-DoF and nadir 4-DoF),
//!   refinement, covariance and trust checks.
//! * [`consensus`]: the sample-consensus engine both RANSACs run on.
//! * [`angle`]: wrapping and differences of angles in degrees.
//! * `linalg`: the small eigen problems, Hartley normalization and SO(3)
//!   exponential the solvers share (crate-internal).

pub mod angle;
pub mod consensus;
pub(crate) mod linalg;
pub mod pnp;
pub mod ransac;
pub mod transform2d;

//! Geometry from correspondences: 2-D transforms between a view and a tile,
//! and the camera pose from points on the ground.
//!
//! * [`transform2d`]: 2-D transform models and their least-squares fits.
//! * [`ransac`]: seeded RANSAC over the 2-D transform models.
//! * [`pnp`]: planar perspective-n-point (general 6-DoF and nadir 4-DoF),
//!   refinement, covariance and trust checks.

pub mod pnp;
pub mod ransac;
pub mod transform2d;

//! The correspondences prepared for solving, in a local frame around their mean.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in the parent
// module: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Vector3};

use crate::imagery::camera::Camera;
use crate::{Error, Result};

use super::pose::Pose;
use super::Correspondence;

/// Points prepared for solving: world minus its mean, normalized image
/// coordinates, pixel observations.
pub(super) struct Problem<'a> {
    pub(super) camera: &'a Camera,
    pub(super) origin: Vector3<f64>,
    pub(super) world: Vec<Vector3<f64>>,
    pub(super) uv: Vec<[f64; 2]>,
    pub(super) px: Vec<[f64; 2]>,
}

/// A pose in the problem's local frame: rotation and camera centre.
#[derive(Clone, Copy, Debug)]
pub(super) struct LocalPose {
    pub(super) r: Matrix3<f64>,
    pub(super) c: Vector3<f64>,
}

impl LocalPose {
    pub(super) fn from_rt(r: Matrix3<f64>, t: Vector3<f64>) -> LocalPose {
        LocalPose { r, c: -(r.transpose() * t) }
    }
}

impl Problem<'_> {
    /// Squared pixel reprojection error of point `i`, `None` if it is not in
    /// front of the camera.
    pub(super) fn sq_error(&self, pose: &LocalPose, i: usize) -> Option<f64> {
        let p = pose.r * (self.world[i] - pose.c);
        if !(p.z > 0.0) {
            return None;
        }
        let ex = self.camera.fx * (p.x / p.z - self.uv[i][0]);
        let ey = self.camera.fy * (p.y / p.z - self.uv[i][1]);
        Some(ex * ex + ey * ey)
    }

    /// Inlier count and error sum of the inliers.
    pub(super) fn score(&self, pose: &LocalPose, thr2: f64) -> (usize, f64) {
        let mut count = 0;
        let mut sum = 0.0;
        for i in 0..self.world.len() {
            if let Some(e) = self.sq_error(pose, i) {
                if e <= thr2 {
                    count += 1;
                    sum += e;
                }
            }
        }
        (count, sum)
    }

    pub(super) fn inliers(&self, pose: &LocalPose, thr2: f64) -> Vec<usize> {
        (0..self.world.len())
            .filter(|&i| self.sq_error(pose, i).is_some_and(|e| e <= thr2))
            .collect()
    }

    pub(super) fn to_world_pose(&self, pose: &LocalPose) -> Pose {
        Pose::from_centre(
            pose.r,
            [pose.c.x + self.origin.x, pose.c.y + self.origin.y, pose.c.z + self.origin.z],
        )
    }
}

/// Validates the input and moves it to the local frame around the mean.
pub(super) fn prepare<'a>(
    correspondences: &[Correspondence],
    camera: &'a Camera,
) -> Result<Problem<'a>> {
    let n = correspondences.len();
    let mut origin = Vector3::zeros();
    for (i, c) in correspondences.iter().enumerate() {
        if !c.image_px.iter().chain(c.world_m.iter()).all(|v| v.is_finite()) {
            return Err(Error::bad_input(
                format!("PnP correspondence {i}"),
                "has a non-finite coordinate",
            ));
        }
        origin += Vector3::from(c.world_m);
    }
    if n > 0 {
        origin /= n as f64;
    }
    let world: Vec<Vector3<f64>> =
        correspondences.iter().map(|c| Vector3::from(c.world_m) - origin).collect();
    if world.iter().any(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
        return Err(Error::bad_input("PnP world points", "are too large to centre"));
    }
    let uv = correspondences.iter().map(|c| camera.normalize(c.image_px)).collect();
    let px = correspondences.iter().map(|c| c.image_px).collect();
    Ok(Problem { camera, origin, world, uv, px })
}

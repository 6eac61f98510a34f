//! Where a reranked tile on its own says the photo looks, compared with a
//! fix: the ground point under the photo's principal point.
//!
//! A fix and a tile whose inliers contradict it are two hypotheses of where
//! the photo was taken. Both are reduced to the same quantity, the ground
//! point the principal ray meets: from the fix's pose exactly, from the
//! tile's inliers by a least-squares affine map from photo pixels to ground
//! metres (exact for a nadir photo of flat ground, a first-order
//! approximation of the homography of an oblique one). For a nadir photo
//! the point lies under the camera, so the offset between two hypotheses is
//! the offset between their camera positions.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in `geometry::pnp`: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Vector3};

use crate::error::Result;
use crate::geo::georef::TileGeoref;
use crate::imagery::camera::Camera;
use crate::pipeline::rerank::RankedCandidate;

use super::estimate::PositionEstimate;
use super::frame::{georef_of, lift_to_ground};

/// Fewest inlier pairs an affine ground map is fitted to (3 determine it;
/// more make the fit an average rather than an interpolation of chance pairs).
pub const MIN_AFFINE_PAIRS: usize = 6;

impl PositionEstimate {
    /// `[east, north]` metres, in the fix's ground frame, of the ground
    /// point on the photo's principal ray; `None` without a pose or for a
    /// ray that does not meet the ground in front of the camera.
    pub fn principal_ground_m(&self) -> Option<[f64; 2]> {
        let s = self.solved.as_ref()?;
        let c = s.pose.centre();
        let r = s.pose.rotation;
        // The optical axis in world axes: the third row of world → camera.
        let axis = [r[(2, 0)], r[(2, 1)], r[(2, 2)]];
        if !(axis[2] < 0.0) {
            return None;
        }
        let t = -c[2] / axis[2];
        Some([c[0] + t * axis[0], c[1] + t * axis[1]])
    }

    /// `[east, north]` metres from [`PositionEstimate::principal_ground_m`]
    /// to where candidate `c`'s own RANSAC inliers put the principal point
    /// on the ground (the module docs). `None` without a pose, with fewer
    /// than [`MIN_AFFINE_PAIRS`] inliers, for inliers in a line (no affine
    /// map), or for a tile the fix's frame cannot express.
    pub fn candidate_offset_m(
        &self,
        c: &RankedCandidate,
        tiles: &[TileGeoref],
        camera: &Camera,
    ) -> Result<Option<[f64; 2]>> {
        let (Some(s), Some(here)) = (&self.solved, self.principal_ground_m()) else {
            return Ok(None);
        };
        if c.inliers.len() < MIN_AFFINE_PAIRS {
            return Ok(None);
        }
        let tile = georef_of(tiles, c.tile)?;
        let mut pairs = Vec::with_capacity(c.inliers.len());
        for p in &c.inliers {
            let Ok(g) = lift_to_ground(tile, &s.frame, p.tile_px) else { return Ok(None) };
            pairs.push((p.query_px, [g[0], g[1]]));
        }
        Ok(affine_at(&pairs, [camera.cx, camera.cy]).map(|g| [g[0] - here[0], g[1] - here[1]]))
    }
}

/// The least-squares affine map of `pairs` (`(from, to)`) evaluated at `at`;
/// `None` when the `from` points do not span the plane.
fn affine_at(pairs: &[([f64; 2], [f64; 2])], at: [f64; 2]) -> Option<[f64; 2]> {
    let n = pairs.len() as f64;
    let mean = |k: usize| pairs.iter().map(|p| p.0[k]).sum::<f64>() / n;
    let origin = [mean(0), mean(1)];
    // Normal equations in coordinates centred (and scaled) on the `from` points.
    let scale = pairs
        .iter()
        .map(|p| libm::hypot(p.0[0] - origin[0], p.0[1] - origin[1]))
        .fold(0.0f64, f64::max);
    if !(scale > 0.0) || !scale.is_finite() {
        return None;
    }
    let local =
        |q: [f64; 2]| Vector3::new((q[0] - origin[0]) / scale, (q[1] - origin[1]) / scale, 1.0);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (from, _) in pairs {
        let a = local(*from);
        sxx += a[0] * a[0] / n;
        sxy += a[0] * a[1] / n;
        syy += a[1] * a[1] / n;
    }
    // Points in a line (to rounding) span no plane: in these scaled
    // coordinates a spread of 10⁻⁴ of the widest is a line.
    if !(sxx * syy - sxy * sxy > 1e-8) {
        return None;
    }
    let mut ata = Matrix3::zeros();
    let mut atb = [Vector3::zeros(), Vector3::zeros()];
    for (from, to) in pairs {
        let a = local(*from);
        ata += a * a.transpose();
        for k in 0..2 {
            atb[k] += a * to[k];
        }
    }
    let chol = ata.cholesky()?;
    let x = local(at);
    let out = [chol.solve(&atb[0]).dot(&x), chol.solve(&atb[1]).dot(&x)];
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_affine_map_is_recovered_at_any_point() {
        let map = |p: [f64; 2]| [0.5 * p[0] - 0.2 * p[1] + 30.0, 0.1 * p[0] + 0.4 * p[1] - 7.0];
        let pairs: Vec<_> =
            [[0.0, 0.0], [100.0, 0.0], [0.0, 80.0], [60.0, 50.0], [10.0, 90.0], [95.0, 70.0]]
                .iter()
                .map(|&p| (p, map(p)))
                .collect();
        let at = [2000.0, -500.0];
        let got = affine_at(&pairs, at).unwrap();
        let want = map(at);
        assert!((got[0] - want[0]).abs() < 1e-6 && (got[1] - want[1]).abs() < 1e-6, "{got:?}");
    }

    fn fix_with_pose(rotation: nalgebra::Matrix3<f64>, centre: [f64; 3]) -> PositionEstimate {
        use crate::geometry::pnp::Pose;
        use crate::pipeline::position::{GroundFrame, SolvedPose};
        PositionEstimate {
            solved: Some(SolvedPose {
                frame: GroundFrame::Unanchored { origin: [0.0, 0.0] },
                pose: Pose::from_centre(rotation, centre),
                threshold_px: 10.0,
            }),
            ..PositionEstimate::not_localized("test")
        }
    }

    #[test]
    fn a_nadir_camera_sees_the_ground_below_it_at_its_principal_point() {
        // Camera x east, y south, z down.
        let nadir = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let g = fix_with_pose(nadir, [12.0, -7.0, 40.0]).principal_ground_m().unwrap();
        assert!((g[0] - 12.0).abs() < 1e-9 && (g[1] + 7.0).abs() < 1e-9, "{g:?}");
    }

    #[test]
    fn a_tilted_camera_sees_the_ground_ahead_and_a_level_one_none() {
        // Looking north, tilted 45° down from the horizon.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let tilted = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -s, -s, 0.0, s, -s);
        let g = fix_with_pose(tilted, [0.0, 0.0, 50.0]).principal_ground_m().unwrap();
        assert!(g[0].abs() < 1e-9 && (g[1] - 50.0).abs() < 1e-9, "{g:?}");
        let level = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        assert_eq!(fix_with_pose(level, [0.0, 0.0, 50.0]).principal_ground_m(), None);
    }

    #[test]
    fn collinear_points_have_no_affine_map() {
        let pairs: Vec<_> = (0..8).map(|i| ([i as f64, 2.0 * i as f64], [i as f64, 0.0])).collect();
        assert_eq!(affine_at(&pairs, [0.0, 0.0]), None);
    }
}

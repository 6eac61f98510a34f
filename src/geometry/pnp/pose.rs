//! The rigid world → camera transform a solve returns.

use nalgebra::{Matrix3, Vector3};

use crate::geometry::angle::wrap_degrees;
use crate::imagery::camera::Camera;

/// A rigid world → camera transform: `x_cam = rotation · X + translation`
/// (metres; camera frame x right, y down, z forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation world → camera (its rows are the camera axes in world axes).
    pub rotation: Matrix3<f64>,
    /// Translation in the camera frame, metres.
    pub translation: Vector3<f64>,
}

impl serde::Serialize for Pose {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        #[derive(serde::Serialize)]
        struct Plain {
            rotation: [[f64; 3]; 3],
            translation: [f64; 3],
        }
        let r = &self.rotation;
        Plain {
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            translation: [self.translation.x, self.translation.y, self.translation.z],
        }
        .serialize(s)
    }
}

impl Pose {
    /// The pose whose rotation is `rotation` and whose camera centre is
    /// `centre` (world metres): `t = −R·C`.
    pub fn from_centre(rotation: Matrix3<f64>, centre: [f64; 3]) -> Pose {
        Pose { rotation, translation: -(rotation * Vector3::from(centre)) }
    }

    /// Camera centre in world metres, `C = −Rᵀt`.
    pub fn centre(&self) -> [f64; 3] {
        let c = -(self.rotation.transpose() * self.translation);
        [c.x, c.y, c.z]
    }

    /// A world point in the camera frame, metres.
    pub fn transform(&self, world_m: [f64; 3]) -> [f64; 3] {
        let p = self.rotation * Vector3::from(world_m) + self.translation;
        [p.x, p.y, p.z]
    }

    /// Pixel of a world point, or `None` when it is not in front of the camera.
    pub fn project(&self, camera: &Camera, world_m: [f64; 3]) -> Option<[f64; 2]> {
        camera.project(self.transform(world_m))
    }

    /// Heading in degrees clockwise from north, in `[0, 360)`.
    ///
    /// It is the azimuth of the horizontal part of `z_cam − y_cam` (optical
    /// axis plus image-up, in world axes). For a nadir camera that is the
    /// direction the top of the image points to (DJI's gimbal yaw); for a
    /// forward-looking camera it is the direction it looks; for a camera
    /// without roll the two agree at every tilt. When that vector is vertical
    /// (a camera looking 45° up or down while upside down), it falls back to
    /// the image-right axis turned 90° anticlockwise.
    pub fn heading_deg(&self) -> f64 {
        let r = &self.rotation;
        let (de, dn) = (r[(2, 0)] - r[(1, 0)], r[(2, 1)] - r[(1, 1)]);
        let az = if de * de + dn * dn > 1e-18 {
            libm::atan2(de, dn).to_degrees()
        } else {
            libm::atan2(r[(0, 0)], r[(0, 1)]).to_degrees() - 90.0
        };
        wrap_degrees(az)
    }

    /// Angle in degrees, in `[0, 180]`, between the optical axis and nadir
    /// (straight down): 0 for a nadir camera, 90 for a horizontal one.
    pub fn tilt_deg(&self) -> f64 {
        let down = -self.rotation[(2, 2)];
        libm::acos(down.clamp(-1.0, 1.0)).to_degrees()
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::geometry::pnp::test_support::*;

    #[test]
    fn look_pose_matches_heading_and_tilt_definitions() {
        for (h, t) in
            [(0.0, 0.0), (90.0, 0.0), (180.0, 30.0), (250.0, 45.0), (359.0, 89.0), (10.0, 90.0)]
        {
            let p = look_pose(h, t, [0.0, 0.0, 40.0]);
            assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
            assert!(angle_diff(p.heading_deg(), h) < 1e-9, "{h} {t}: {}", p.heading_deg());
            assert!((p.tilt_deg() - t).abs() < 1e-9);
        }
        // Nadir, image top towards north: camera x = east, y = south, z = down.
        let p = look_pose(0.0, 0.0, [0.0, 0.0, 1.0]);
        assert!(
            (p.rotation - Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)).norm()
                < 1e-12
        );
        // The fallback branch: z − y vertical (upside-down camera looking 45° down).
        let r = Matrix3::from_rows(&[
            Vector3::new(-1.0, 0.0, 0.0).transpose(),
            Vector3::new(0.0, (0.5f64).sqrt(), (0.5f64).sqrt()).transpose(),
            Vector3::new(0.0, (0.5f64).sqrt(), -(0.5f64).sqrt()).transpose(),
        ]);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        let p = Pose { rotation: r, translation: Vector3::zeros() };
        assert!(angle_diff(p.heading_deg(), 180.0) < 1e-9, "{}", p.heading_deg());
    }
}

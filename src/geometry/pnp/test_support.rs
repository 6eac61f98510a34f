//! Synthetic cameras and scenes for the PnP unit tests.

use nalgebra::{Matrix3, Vector3};

use crate::imagery::camera::Camera;
use crate::rng::SplitMix64;

use super::{Correspondence, PnpParams, Pose};

pub(crate) use crate::geometry::angle::angle_difference_deg as angle_diff;

const PI: f64 = std::f64::consts::PI;

/// Camera looking along `heading_deg` (clockwise from north), tilted
/// `tilt_deg` forward from nadir, no roll, centred at `centre`.
pub(crate) fn look_pose(heading_deg: f64, tilt_deg: f64, centre: [f64; 3]) -> Pose {
    let (h, t) = (heading_deg.to_radians(), tilt_deg.to_radians());
    let f = Vector3::new(h.sin(), h.cos(), 0.0);
    let right = Vector3::new(h.cos(), -h.sin(), 0.0);
    let up = Vector3::z();
    let z = -up * t.cos() + f * t.sin();
    let y = -(f * t.cos() + up * t.sin());
    let r = Matrix3::from_rows(&[right.transpose(), y.transpose(), z.transpose()]);
    Pose::from_centre(r, centre)
}

pub(crate) fn gauss(rng: &mut SplitMix64) -> f64 {
    let u1 = rng.next_f64().max(1e-300);
    let u2 = rng.next_f64();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

pub(crate) struct Scene {
    pub(crate) corr: Vec<Correspondence>,
    pub(crate) is_inlier: Vec<bool>,
}

/// Ground points (z = 0) seen by `pose` at uniformly random pixels of the
/// region `[x0, x1] × [y0, y1]` (fractions of the image), pixel noise σ,
/// and a fraction of outliers moved ≥ 50 px at random.
pub(crate) fn scene_in(
    cam: &Camera,
    pose: &Pose,
    n: usize,
    noise_px: f64,
    outlier_frac: f64,
    seed: u64,
    region: [f64; 4],
) -> Scene {
    let mut rng = SplitMix64::new(seed);
    let c = Vector3::from(pose.centre());
    let mut corr = Vec::new();
    let mut is_inlier = Vec::new();
    while corr.len() < n {
        let x = (region[0] + (region[1] - region[0]) * rng.next_f64()) * cam.width as f64 - 0.5;
        let y = (region[2] + (region[3] - region[2]) * rng.next_f64()) * cam.height as f64 - 0.5;
        let d = pose.rotation.transpose() * Vector3::from(cam.unproject_ray([x, y]));
        if d.z > -0.05 {
            continue;
        }
        let w = c + d * (-c.z / d.z);
        let outlier = rng.next_f64() < outlier_frac;
        let mut px = [x + noise_px * gauss(&mut rng), y + noise_px * gauss(&mut rng)];
        if outlier {
            loop {
                let q = [
                    rng.next_f64() * cam.width as f64 - 0.5,
                    rng.next_f64() * cam.height as f64 - 0.5,
                ];
                if (q[0] - x).hypot(q[1] - y) > 50.0 {
                    px = q;
                    break;
                }
            }
        }
        corr.push(Correspondence { image_px: px, world_m: [w.x, w.y, 0.0] });
        is_inlier.push(!outlier);
    }
    Scene { corr, is_inlier }
}

pub(crate) fn scene(
    cam: &Camera,
    pose: &Pose,
    n: usize,
    noise_px: f64,
    outlier_frac: f64,
    seed: u64,
) -> Scene {
    scene_in(cam, pose, n, noise_px, outlier_frac, seed, [0.0, 1.0, 0.0, 1.0])
}

pub(crate) fn cam1000() -> Camera {
    Camera::new(1000, 750, 800.0, 800.0, 499.5, 374.5).unwrap()
}

pub(crate) fn params_for(cam: &Camera) -> PnpParams {
    PnpParams::default().scaled_for_image(cam.width, cam.height)
}

pub(crate) fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

pub(crate) fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let m = a.transpose() * b;
    (((m.trace() - 1.0) / 2.0).clamp(-1.0, 1.0)).acos()
}

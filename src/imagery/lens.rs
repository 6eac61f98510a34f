//! Lens distortion: OpenCV's Brown–Conrady model with its rational radial
//! terms, and the map between a photo's raw pixels and the *ideal* pixels of
//! the pinhole [`Camera`] the solvers use.
//!
//! # Model
//!
//! For an ideal normalized point `(x, y)` (a ray at depth 1, see
//! [`Camera::normalize`]) and `r² = x² + y²`, the lens puts it at
//!
//! ```text
//! x_d = x·k(r²) + 2·p1·x·y + p2·(r² + 2x²)
//! y_d = y·k(r²) + p1·(r² + 2y²) + 2·p2·x·y
//! k(s) = (1 + k1·s + k2·s² + k3·s³) / (1 + k4·s + k5·s² + k6·s³)
//! ```
//!
//! and the raw pixel is `(fx·x_d + cx, fy·y_d + cy)` — exactly OpenCV's
//! `projectPoints` with `distCoeffs = (k1, k2, p1, p2, k3, k4, k5, k6)`, the
//! order DJI writes in its XMP `DewarpData` (first five) and `DewarpDataK6`.
//!
//! # Why the views are dewarped, not the keypoints
//!
//! [`crate::features::views`] samples the photo at `distort(ideal)` for every network
//! input pixel, so the network sees an undistorted view and every keypoint
//! it returns is already in ideal pixels: the tiles' RANSAC sees the true
//! (near-affine) geometry, and the PnP the pinhole it models. Moving only the
//! keypoints would leave the descriptors computed on locally squeezed ground
//! (a lens with `k1 = −0.27`, as DJI's Phantom 4 RTK, shrinks the image's
//! edge by a fifth). The cost is one model evaluation per input pixel.
//!
//! A photo without coefficients (Brighton's Phantom 3) is solved as a
//! pinhole: a mild consumer lens leaves residuals well below the matching
//! noise (`docs/design.md`, "Lens distortion: dewarped views, not keypoints").

use crate::imagery::camera::Camera;
use crate::{Error, Result};

/// Newton steps [`Lens::undistort_px`] takes at most.
pub const UNDISTORT_MAX_STEPS: u32 = 50;

/// Normalized distance below which [`Lens::undistort_px`] has converged
/// (1e-12 focal lengths: nanometres on a 4000 px photo).
pub const UNDISTORT_TOLERANCE: f64 = 1e-12;

/// Radial samples per focal length in the fold check of [`Lens::new`].
pub const FOLD_SCAN_STEPS_PER_UNIT: f64 = 4000.0;

/// Largest ideal radius, in focal lengths, the fold check explores (a 170°
/// field of view): a lens whose model needs more to reach the photo's
/// corners is refused.
pub const MAX_IDEAL_RADIUS: f64 = 11.5;

/// Ideal points up to this factor beyond the ideal radius of the photo's
/// farthest corner are still mapped by [`Lens::distort_px`] (they fall
/// outside the photo anyway; the margin absorbs the tangential terms).
pub const IDEAL_RADIUS_MARGIN: f64 = 1.05;

/// Brown–Conrady distortion coefficients in OpenCV's order (module docs).
/// Zero everywhere is no distortion.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Distortion {
    /// Radial, r².
    pub k1: f64,
    /// Radial, r⁴.
    pub k2: f64,
    /// Tangential (decentring), y-led.
    pub p1: f64,
    /// Tangential (decentring), x-led.
    pub p2: f64,
    /// Radial, r⁶.
    pub k3: f64,
    /// Rational radial denominator, r².
    #[serde(default)]
    pub k4: f64,
    /// Rational radial denominator, r⁴.
    #[serde(default)]
    pub k5: f64,
    /// Rational radial denominator, r⁶.
    #[serde(default)]
    pub k6: f64,
}

impl Distortion {
    /// Coefficients from OpenCV's `distCoeffs` list: 4 (`k1 k2 p1 p2`), 5
    /// (`… k3`) or 8 (`… k4 k5 k6`) finite numbers. Longer lists (thin
    /// prism, tilted sensor) are [`Error::Unsupported`]; other lengths and
    /// non-finite values are [`Error::BadInput`].
    pub fn from_opencv(coefficients: &[f64]) -> Result<Distortion> {
        let what = "distortion coefficients";
        if coefficients.len() > 8 {
            return Err(Error::unsupported(
                what,
                format!(
                    "{} coefficients: only OpenCV's 4, 5 or 8 (k1 k2 p1 p2 [k3 [k4 k5 k6]]) are implemented",
                    coefficients.len()
                ),
            ));
        }
        if ![4, 5, 8].contains(&coefficients.len()) {
            return Err(Error::bad_input(
                what,
                format!("{} numbers; give 4, 5 or 8 (OpenCV's order)", coefficients.len()),
            ));
        }
        if let Some(v) = coefficients.iter().find(|v| !v.is_finite()) {
            return Err(Error::bad_input(what, format!("{v} is not finite")));
        }
        let at = |i: usize| coefficients.get(i).copied().unwrap_or(0.0);
        Ok(Distortion {
            k1: at(0),
            k2: at(1),
            p1: at(2),
            p2: at(3),
            k3: at(4),
            k4: at(5),
            k5: at(6),
            k6: at(7),
        })
    }

    /// True when every coefficient is zero (the pinhole itself).
    pub fn is_identity(&self) -> bool {
        *self == Distortion::default()
    }

    /// The radial factor `k(s)` and its derivative `dk/ds` at `s = r²`;
    /// `None` where the denominator vanishes or changes sign.
    fn radial(&self, s: f64) -> Option<(f64, f64)> {
        let a = 1.0 + s * (self.k1 + s * (self.k2 + s * self.k3));
        let b = 1.0 + s * (self.k4 + s * (self.k5 + s * self.k6));
        if b.is_nan() || b <= 0.0 {
            return None;
        }
        let da = self.k1 + s * (2.0 * self.k2 + 3.0 * s * self.k3);
        let db = self.k4 + s * (2.0 * self.k5 + 3.0 * s * self.k6);
        Some((a / b, (da * b - a * db) / (b * b)))
    }

    /// The distorted normalized point of the ideal normalized point `p`, and
    /// the Jacobian `∂(x_d, y_d)/∂(x, y)` (rows x_d, y_d); `None` where the
    /// rational factor is undefined.
    fn distort_with_jacobian(&self, [x, y]: [f64; 2]) -> Option<([f64; 2], [[f64; 2]; 2])> {
        let s = x * x + y * y;
        let (k, dk) = self.radial(s)?;
        let (p1, p2) = (self.p1, self.p2);
        let d = [
            x * k + 2.0 * p1 * x * y + p2 * (s + 2.0 * x * x),
            y * k + p1 * (s + 2.0 * y * y) + 2.0 * p2 * x * y,
        ];
        let cross = 2.0 * x * y * dk + 2.0 * p1 * x + 2.0 * p2 * y;
        let j = [
            [k + 2.0 * x * x * dk + 2.0 * p1 * y + 6.0 * p2 * x, cross],
            [cross, k + 2.0 * y * y * dk + 6.0 * p1 * y + 2.0 * p2 * x],
        ];
        (d.iter().chain(j.iter().flatten()).all(|v| v.is_finite())).then_some((d, j))
    }

    /// The distorted normalized point of the ideal normalized point `p`
    /// (module docs); `None` where the rational factor is undefined.
    pub fn distort_normalized(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        self.distort_with_jacobian(p).map(|(d, _)| d)
    }
}

/// A photo's pinhole camera and its lens distortion, checked to be
/// one-to-one over the photo ([`Lens::new`]).
///
/// *Raw* pixels are the photo's own (crate pixel convention); *ideal* pixels
/// are where the same rays land through `camera` without distortion. Both
/// share `camera`'s K.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Lens {
    /// The pinhole of the ideal pixels (and the K of the distortion model).
    pub camera: Camera,
    /// The coefficients.
    pub distortion: Distortion,
    /// Ideal normalized radius beyond which [`Lens::distort_px`] answers
    /// `None` ([`IDEAL_RADIUS_MARGIN`] past the photo's farthest corner).
    max_ideal_radius: f64,
}

impl Lens {
    /// A lens for `camera`'s photo.
    ///
    /// Errors ([`Error::BadInput`]) when the model is not one-to-one between
    /// the principal point and the photo's farthest corner — its radial
    /// profile `r·k(r²)` stops growing before it reaches that corner, which
    /// coefficients fitted on a narrower sensor or a wrong focal length do —
    /// or when a corner of the photo cannot be undistorted.
    pub fn new(camera: Camera, distortion: Distortion) -> Result<Lens> {
        camera.validate()?;
        let what = "lens distortion";
        let (w, h) = (f64::from(camera.width) - 0.5, f64::from(camera.height) - 0.5);
        let corners = [[-0.5, -0.5], [w, -0.5], [w, h], [-0.5, h]];
        let raw_radius = corners
            .iter()
            .map(|&c| {
                let [x, y] = camera.normalize(c);
                libm::hypot(x, y)
            })
            .fold(0.0f64, f64::max);
        let folds = || {
            Error::bad_input(
                what,
                format!(
                    "the model {distortion:?} folds before the photo's corners (raw radius {raw_radius:.3} focal lengths): it does not fit this camera"
                ),
            )
        };
        let radial = match radial_walk(&distortion, raw_radius, MAX_IDEAL_RADIUS) {
            Ok(Some(r)) => r,
            _ => return Err(folds()),
        };
        let mut lens = Lens { camera, distortion, max_ideal_radius: MAX_IDEAL_RADIUS };
        // With tangential terms a corner's ray can lie beyond the radial preimage.
        let mut farthest = radial;
        for c in corners {
            let ideal = lens.undistort_px(c).ok_or_else(|| {
                Error::bad_input(what, format!("the photo corner {c:?} cannot be undistorted"))
            })?;
            let [x, y] = camera.normalize(ideal);
            farthest = farthest.max(libm::hypot(x, y));
        }
        lens.max_ideal_radius = farthest * IDEAL_RADIUS_MARGIN;
        if radial_walk(&distortion, f64::INFINITY, lens.max_ideal_radius).is_err() {
            return Err(folds());
        }
        Ok(lens)
    }

    /// Raw pixel of the ideal pixel `ideal`; `None` beyond the radius the
    /// model was checked over (such rays miss the photo).
    pub fn distort_px(&self, ideal: [f64; 2]) -> Option<[f64; 2]> {
        let c = &self.camera;
        let p = c.normalize(ideal);
        if libm::hypot(p[0], p[1]) > self.max_ideal_radius {
            return None;
        }
        let [x, y] = self.distortion.distort_normalized(p)?;
        Some([c.fx * x + c.cx, c.fy * y + c.cy])
    }

    /// Ideal pixel of the raw pixel `raw` (Newton's method on the model from
    /// the raw point, as OpenCV's `undistortPoints` with an iteration
    /// criterion); `None` when it does not converge within
    /// [`UNDISTORT_MAX_STEPS`] or lands where the model folds.
    pub fn undistort_px(&self, raw: [f64; 2]) -> Option<[f64; 2]> {
        let c = &self.camera;
        let target = c.normalize(raw);
        let mut p = target;
        for _ in 0..UNDISTORT_MAX_STEPS {
            let (d, j) = self.distortion.distort_with_jacobian(p)?;
            let r = [d[0] - target[0], d[1] - target[1]];
            if libm::hypot(r[0], r[1]) <= UNDISTORT_TOLERANCE {
                let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
                let inside = libm::hypot(p[0], p[1]) <= self.max_ideal_radius;
                return (det > 0.0 && inside).then_some([c.fx * p[0] + c.cx, c.fy * p[1] + c.cy]);
            }
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if det.is_nan() || det.abs() <= f64::MIN_POSITIVE {
                return None;
            }
            p[0] -= (j[1][1] * r[0] - j[0][1] * r[1]) / det;
            p[1] -= (j[0][0] * r[1] - j[1][0] * r[0]) / det;
        }
        None
    }

    /// The photo's corners (TL, TR, BR, BL: the outer corners of its corner
    /// pixels) in ideal pixels; `None` if one cannot be undistorted.
    pub fn ideal_corners(&self) -> Option<[[f64; 2]; 4]> {
        let (w, h) = (f64::from(self.camera.width) - 0.5, f64::from(self.camera.height) - 0.5);
        let mut out = [[0.0; 2]; 4];
        for (o, c) in out.iter_mut().zip([[-0.5, -0.5], [w, -0.5], [w, h], [-0.5, h]]) {
            *o = self.undistort_px(c)?;
        }
        Some(out)
    }
}

/// Walks the radial profile `r·k(r²)` outward from 0 in steps of
/// `1 / FOLD_SCAN_STEPS_PER_UNIT` up to `end`: `Ok(Some(r))` at the first
/// radius whose image reaches `target`, `Ok(None)` if none does by `end`,
/// `Err(())` if the profile stops increasing strictly (the model folds) or is
/// undefined first.
fn radial_walk(d: &Distortion, target: f64, end: f64) -> std::result::Result<Option<f64>, ()> {
    let steps = (end.min(MAX_IDEAL_RADIUS * IDEAL_RADIUS_MARGIN) * FOLD_SCAN_STEPS_PER_UNIT).ceil();
    let mut previous = 0.0f64;
    for i in 1..=(steps.max(1.0) as u32) {
        let r = f64::from(i) / FOLD_SCAN_STEPS_PER_UNIT;
        let image = match d.radial(r * r) {
            Some((k, _)) if r * k > previous => r * k,
            _ => return Err(()),
        };
        if image >= target {
            return Ok(Some(r));
        }
        previous = image;
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// DJI's Phantom 4 RTK `DewarpData` coefficients (k1 k2 p1 p2 k3), as
    /// published in its XMP.
    const P4RTK: [f64; 5] = [-0.269478, 0.115681, -0.0000875619, -0.000306177, -0.0357628];

    fn p4rtk_lens() -> Lens {
        // Its own 5472 × 3648 sensor and calibrated focal length.
        let cam = Camera::new(5472, 3648, 3659.78, 3653.17, 2735.5 - 7.71, 1823.5 + 45.9).unwrap();
        Lens::new(cam, Distortion::from_opencv(&P4RTK).unwrap()).unwrap()
    }

    #[test]
    fn undistort_inverts_distort_over_the_whole_photo() {
        let lens = p4rtk_lens();
        for j in 0..=16 {
            for i in 0..=16 {
                let raw = [f64::from(i) * 5471.0 / 16.0, f64::from(j) * 3647.0 / 16.0];
                let ideal = lens.undistort_px(raw).unwrap();
                let back = lens.distort_px(ideal).unwrap();
                assert!(libm::hypot(back[0] - raw[0], back[1] - raw[1]) < 1e-6, "{raw:?}");
            }
        }
        // Barrel: a corner's ray lies farther out than its raw pixel.
        let [x, y] = lens.undistort_px([0.0, 0.0]).unwrap();
        assert!(x < -100.0 && y < -100.0, "{x} {y}");
    }

    #[test]
    fn zero_coefficients_are_the_pinhole() {
        let cam = Camera::new(400, 300, 350.0, 351.0, 200.0, 149.0).unwrap();
        let lens = Lens::new(cam, Distortion::default()).unwrap();
        assert!(lens.distortion.is_identity());
        for p in [[0.0, 0.0], [399.0, 10.0], [123.4, 299.0]] {
            assert_eq!(lens.undistort_px(p), Some(p));
            let q = lens.distort_px(p).unwrap();
            assert!((q[0] - p[0]).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9);
        }
    }

    #[test]
    fn the_rational_and_tangential_terms_follow_the_formula() {
        let d = Distortion::from_opencv(&[0.1, -0.02, 0.001, -0.002, 0.003, 0.05, 0.01, -0.001])
            .unwrap();
        let (x, y) = (0.3, -0.2);
        let s: f64 = x * x + y * y;
        let k = (1.0 + 0.1 * s - 0.02 * s * s + 0.003 * s.powi(3))
            / (1.0 + 0.05 * s + 0.01 * s * s - 0.001 * s.powi(3));
        let want = [
            x * k + 2.0 * 0.001 * x * y - 0.002 * (s + 2.0 * x * x),
            y * k + 0.001 * (s + 2.0 * y * y) + 2.0 * -0.002 * x * y,
        ];
        let got = d.distort_normalized([x, y]).unwrap();
        assert!((got[0] - want[0]).abs() < 1e-15 && (got[1] - want[1]).abs() < 1e-15);
        // The analytic Jacobian against central differences.
        let (_, j) = d.distort_with_jacobian([x, y]).unwrap();
        let e = 1e-6;
        for (col, step) in [[e, 0.0], [0.0, e]].iter().enumerate() {
            let plus = d.distort_normalized([x + step[0], y + step[1]]).unwrap();
            let minus = d.distort_normalized([x - step[0], y - step[1]]).unwrap();
            for row in 0..2 {
                let numeric = (plus[row] - minus[row]) / (2.0 * e);
                assert!((j[row][col] - numeric).abs() < 1e-8, "J[{row}][{col}]");
            }
        }
    }

    #[test]
    fn a_model_that_folds_inside_the_photo_is_refused() {
        // The Phantom 4 RTK's coefficients fold at about 0.9 focal lengths; a
        // wider 16:9 photo (corner at 0.98) with them does not fit.
        let cam = Camera::new(4000, 2250, 2340.0, 2340.0, 1999.5, 1124.5).unwrap();
        let e = Lens::new(cam, Distortion::from_opencv(&P4RTK).unwrap()).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::BadInput);
        assert!(e.to_string().contains("folds"), "{e}");
        // A strong but monotonic barrel lens fits it.
        let ok = Distortion::from_opencv(&[-0.15, 0.05, 0.0, 0.0]).unwrap();
        assert!(Lens::new(cam, ok).is_ok());
    }

    #[test]
    fn rays_beyond_the_checked_radius_miss_the_photo() {
        let lens = p4rtk_lens();
        // Far outside, a folding polynomial would map back into the photo.
        let far = [2735.5 + 3.0 * 3659.78, 1823.5];
        assert_eq!(lens.distort_px(far), None);
    }

    #[test]
    fn coefficient_lists_are_checked() {
        assert!(Distortion::from_opencv(&[0.0; 4]).unwrap().is_identity());
        assert_eq!(
            Distortion::from_opencv(&[0.0; 3]).unwrap_err().kind(),
            crate::ErrorKind::BadInput
        );
        assert_eq!(
            Distortion::from_opencv(&[0.0; 12]).unwrap_err().kind(),
            crate::ErrorKind::Unsupported
        );
        assert!(Distortion::from_opencv(&[f64::NAN, 0.0, 0.0, 0.0]).is_err());
    }
}

//! Pinhole camera intrinsics, from EXIF or a documented default field of view.
//!
//! # Conventions
//!
//! * **Pixels** are continuous `(x, y)` = (column, row) with `(0, 0)` at the
//!   *centre* of the top-left pixel, as in OpenCV. The image spans
//!   `[-0.5, width - 0.5] × [-0.5, height - 0.5]` and its centre is
//!   `((width - 1) / 2, (height - 1) / 2)`.
//! * **Camera frame** is OpenCV's: x right, y down, z forward (along the
//!   optical axis). A camera-frame point `(X, Y, Z)` with `Z > 0` projects to
//!   `(fx·X/Z + cx, fy·Y/Z + cy)`.
//! * **No lens distortion** is modelled here: a [`Camera`] is the pinhole of
//!   *ideal* pixels. [`crate::imagery::lens`] maps a distorted photo's raw pixels to
//!   them, from calibrated coefficients (given, or DJI's XMP `DewarpData`);
//!   consumer EXIF carries none.
//!
//! # Where the focal length comes from
//!
//! [`Camera::from_exif`] prefers, in this order:
//!
//! 1. the physical focal length divided by a known sensor width
//!    ([`sensor_width_mm`]) — exact for the full-width 16:9 crops DJI writes;
//! 2. the EXIF 35 mm-equivalent focal length, read with a 36 mm *width*
//!    ([`Camera::from_35mm_equivalent`]; about 4–5 % low for 4:3 sensors);
//! 3. a default horizontal field of view ([`DEFAULT_HFOV_DEG`]).
//!
//! The choice made is returned as an [`IntrinsicsSource`] so that callers can
//! report how trustworthy the intrinsics are.

use crate::{Error, Result};

/// Width in millimetres of the full-frame (35 mm film) format that
/// [`Camera::from_35mm_equivalent`] assumes the equivalent focal length refers to.
///
/// The format is 36 × 24 mm (diagonal 43.27 mm). Using the width is the
/// convention of OpenSfM and OpenDroneMap.
pub const FULL_FRAME_WIDTH_MM: f64 = 36.0;

/// Horizontal field of view, in degrees, assumed when EXIF gives neither a
/// focal length with a known sensor width nor a 35 mm-equivalent focal length.
///
/// 73.74° = 2·atan(18 / 24) is the horizontal view of a 24 mm full-frame-
/// equivalent lens (36 mm width convention). 24 mm equivalent is what DJI
/// ships on its common wide cameras (Phantom 4 Pro's FC6310: 8.8 mm on a
/// 13.2 mm-wide sensor; Mavic Air 2, Mini 2, Air 2S, Mavic 3: 24 mm
/// equivalent). The Phantom 3's FC300S (20 mm equivalent, 81° horizontal) is
/// wider; its focal length is derived from [`sensor_width_mm`] instead.
pub const DEFAULT_HFOV_DEG: f64 = 73.739_795_291_688;

/// Horizontal fields of view, degrees, that EXIF focal lengths may give
/// ([`Camera::from_exif`]). Drone and phone cameras span about 8° (long zoom)
/// to 120° (wide); outside 1°–150° the value is damaged metadata (a focal
/// length of 1/4294967295 mm, a 35 mm-equivalent of 65535 mm), and a pose
/// solved with it would be wrong without any sign of it.
pub const PLAUSIBLE_HFOV_DEG: std::ops::RangeInclusive<f64> = 1.0..=150.0;

/// Largest image side, in pixels, a [`Camera`] may have (2¹⁶): larger values
/// are treated as corrupt metadata.
pub const MAX_IMAGE_SIDE_PX: u32 = 65_536;

/// Pinhole intrinsics of one image, in pixels, without distortion.
///
/// `fx`, `fy` are focal lengths in pixels; `(cx, cy)` is the principal point
/// in the crate's pixel-centre convention (module docs). `width`/`height`
/// are the image size the intrinsics refer to.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal focal length in pixels.
    pub fx: f64,
    /// Vertical focal length in pixels.
    pub fy: f64,
    /// Principal point column, pixel-centre convention.
    pub cx: f64,
    /// Principal point row, pixel-centre convention.
    pub cy: f64,
}

/// How a [`Camera`]'s focal length was obtained (see [`Camera::from_exif`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntrinsicsSource {
    /// EXIF focal length (mm) divided by the sensor width from [`sensor_width_mm`].
    SensorWidth,
    /// EXIF 35 mm-equivalent focal length, 36 mm width convention.
    Equivalent35mm,
    /// No usable EXIF: [`DEFAULT_HFOV_DEG`].
    DefaultFov,
    /// Given by the caller (a calibration), not read from the photo.
    Given,
    /// The factory calibration in the photo's DJI XMP `DewarpData`, with its
    /// lens distortion ([`crate::pipeline::localize::dji_lens`]).
    DjiDewarpData,
}

/// Sensor widths in millimetres of common DJI cameras, keyed by the EXIF
/// `Model` string.
///
/// Values are the nominal widths of the sensor types: 1/2.3-inch = 6.17 mm,
/// 1/2-inch (Sony IMX586, 8000 px × 0.8 µm) = 6.4 mm, 1-inch = 13.2 mm,
/// Four Thirds = 17.3 mm. DJI's 16:9 modes crop the height, not the width, so
/// the width applies to every photo mode.
const SENSOR_WIDTHS_MM: &[(&str, f64)] = &[
    ("FC300S", 6.17),  // Phantom 3 Professional, 1/2.3"
    ("FC300X", 6.17),  // Phantom 3 Advanced, 1/2.3"
    ("FC300C", 6.17),  // Phantom 3 Standard, 1/2.3"
    ("FC330", 6.17),   // Phantom 4, 1/2.3"
    ("FC220", 6.17),   // Mavic Pro, 1/2.3"
    ("FC2103", 6.17),  // Mavic Air, 1/2.3"
    ("FC2220", 6.17),  // Mavic 2 Zoom, 1/2.3"
    ("FC7203", 6.17),  // Mavic Mini, 1/2.3"
    ("FC7303", 6.17),  // Mini 2, 1/2.3"
    ("FC3170", 6.4),   // Mavic Air 2, 1/2"
    ("FC6310", 13.2),  // Phantom 4 Pro, 1"
    ("FC6310S", 13.2), // Phantom 4 Pro V2.0, 1"
    ("FC6310R", 13.2), // Phantom 4 RTK, 1"
    ("FC6510", 13.2),  // Zenmuse X4S, 1"
    ("FC3411", 13.2),  // Air 2S, 1"
    ("L1D-20c", 13.2), // Mavic 2 Pro (Hasselblad), 1"
    ("L2D-20c", 17.3), // Mavic 3 (Hasselblad), Four Thirds
];

/// Sensor width in millimetres of a known DJI camera model (EXIF `Model`,
/// compared case-insensitively after trimming spaces and NULs), or `None`.
///
/// Only models whose sensor size is certain are listed: 1/2.3-inch sensors
/// are 6.17 mm wide, 1-inch sensors 13.2 mm, Four Thirds 17.3 mm.
pub fn sensor_width_mm(camera_model: &str) -> Option<f64> {
    let model = camera_model.trim_matches(|c: char| c.is_whitespace() || c == '\0');
    SENSOR_WIDTHS_MM.iter().find(|(name, _)| name.eq_ignore_ascii_case(model)).map(|&(_, w)| w)
}

fn positive_finite(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::bad_input(what, format!("{v} is not a positive finite number")))
    }
}

fn check_size(width: u32, height: u32) -> Result<()> {
    for (what, v) in [("image width", width), ("image height", height)] {
        if v == 0 {
            return Err(Error::bad_input(what, "is zero"));
        }
        if v > MAX_IMAGE_SIDE_PX {
            return Err(Error::limit(what, MAX_IMAGE_SIDE_PX as u64, v as u64));
        }
    }
    Ok(())
}

/// Principal point at the image centre, pixel-centre convention.
fn centre(width: u32, height: u32) -> (f64, f64) {
    ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0)
}

impl Camera {
    /// A camera from explicit intrinsics; fails unless the size is 1 to
    /// [`MAX_IMAGE_SIDE_PX`], the focal lengths positive and finite and the
    /// principal point finite.
    pub fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Camera> {
        let cam = Camera { width, height, fx, fy, cx, cy };
        cam.validate()?;
        Ok(cam)
    }

    /// Checks the invariants [`Camera::new`] enforces (the fields are public).
    pub fn validate(&self) -> Result<()> {
        check_size(self.width, self.height)?;
        positive_finite("camera fx", self.fx)?;
        positive_finite("camera fy", self.fy)?;
        for (what, v) in [("camera cx", self.cx), ("camera cy", self.cy)] {
            if !v.is_finite() {
                return Err(Error::bad_input(what, format!("{v} is not finite")));
            }
        }
        Ok(())
    }

    /// Square-pixel camera with the principal point at the image centre and
    /// `fx = fy = focal_mm / sensor_width_mm · width`.
    ///
    /// `sensor_width_mm` must be the width of the sensor area that the image's
    /// width covers. For DJI's 16:9 crops of a 4:3 sensor that is the full
    /// sensor width (the crop removes rows): Brighton's FC300S photos,
    /// 4000 × 2250 px, 3.61 mm on 6.17 mm, give fx ≈ 2340 px.
    pub fn from_focal_mm(
        width: u32,
        height: u32,
        focal_mm: f64,
        sensor_width_mm: f64,
    ) -> Result<Camera> {
        check_size(width, height)?;
        let f = positive_finite("focal length (mm)", focal_mm)?;
        let s = positive_finite("sensor width (mm)", sensor_width_mm)?;
        let fx = f / s * width as f64;
        let (cx, cy) = centre(width, height);
        Camera::new(width, height, fx, fx, cx, cy)
    }

    /// Square-pixel camera from a 35 mm-equivalent focal length, assuming it
    /// refers to the 36 mm *width* of full frame ([`FULL_FRAME_WIDTH_MM`]):
    /// `fx = f35_mm / 36 · width`.
    ///
    /// Manufacturers usually compute the equivalent on the *diagonal*
    /// (43.27 mm). For 3:2 sensors both readings agree; for 4:3 sensors the
    /// width reading is about 4 % short, and a 16:9 crop must **not** be read
    /// on its own diagonal (that would be about 10 % short). Brighton's FC300S
    /// (20 mm equivalent, 4000 px wide) gives 2222 px this way against about
    /// 2340 px from [`Camera::from_focal_mm`], which is why a known sensor
    /// width takes precedence in [`Camera::from_exif`].
    pub fn from_35mm_equivalent(width: u32, height: u32, f35_mm: f64) -> Result<Camera> {
        check_size(width, height)?;
        let f = positive_finite("35 mm-equivalent focal length", f35_mm)?;
        Camera::from_focal_mm(width, height, f, FULL_FRAME_WIDTH_MM)
    }

    /// Square-pixel camera whose horizontal field of view, edge to edge of
    /// the `width` pixels, is `hfov_deg` (strictly between 0 and 180):
    /// `fx = (width / 2) / tan(hfov / 2)`.
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64) -> Result<Camera> {
        check_size(width, height)?;
        if !(hfov_deg.is_finite() && hfov_deg > 0.0 && hfov_deg < 180.0) {
            return Err(Error::bad_input(
                "horizontal field of view",
                format!("{hfov_deg}° is not strictly between 0° and 180°"),
            ));
        }
        let half = (hfov_deg / 2.0).to_radians();
        let fx = width as f64 / 2.0 / libm::tan(half);
        let (cx, cy) = centre(width, height);
        Camera::new(width, height, fx, fx, cx, cy)
    }

    /// Intrinsics from what EXIF offers, with the precedence of the module
    /// docs: `focal_mm` with a model known to [`sensor_width_mm`], else
    /// `f35_mm`, else [`DEFAULT_HFOV_DEG`]. Missing, zero, negative or
    /// non-finite EXIF values are skipped, not errors, and so is a value whose
    /// horizontal field of view lies outside [`PLAUSIBLE_HFOV_DEG`]
    /// ([`Camera::implausible_exif_focal`] says which and why).
    ///
    /// Fails only for an unusable image size.
    pub fn from_exif(
        width: u32,
        height: u32,
        focal_mm: Option<f64>,
        f35_mm: Option<f64>,
        model: Option<&str>,
    ) -> Result<(Camera, IntrinsicsSource)> {
        check_size(width, height)?;
        let usable = |v: Option<f64>| v.filter(|v| v.is_finite() && *v > 0.0);
        let plausible = |c: &Camera| PLAUSIBLE_HFOV_DEG.contains(&c.hfov_deg());
        if let (Some(f), Some(s)) = (usable(focal_mm), model.and_then(sensor_width_mm)) {
            if let Some(c) = Camera::from_focal_mm(width, height, f, s).ok().filter(plausible) {
                return Ok((c, IntrinsicsSource::SensorWidth));
            }
        }
        if let Some(f35) = usable(f35_mm) {
            if let Some(c) = Camera::from_35mm_equivalent(width, height, f35).ok().filter(plausible)
            {
                return Ok((c, IntrinsicsSource::Equivalent35mm));
            }
        }
        Ok((Camera::from_hfov(width, height, DEFAULT_HFOV_DEG)?, IntrinsicsSource::DefaultFov))
    }

    /// What [`Camera::from_exif`] ignored of the same arguments because its
    /// field of view is outside [`PLAUSIBLE_HFOV_DEG`], in words naming the
    /// value (one sentence per value); empty when nothing was ignored.
    pub fn implausible_exif_focal(
        width: u32,
        height: u32,
        focal_mm: Option<f64>,
        f35_mm: Option<f64>,
        model: Option<&str>,
    ) -> Vec<String> {
        let usable = |v: Option<f64>| v.filter(|v| v.is_finite() && *v > 0.0);
        let (lo, hi) = (PLAUSIBLE_HFOV_DEG.start(), PLAUSIBLE_HFOV_DEG.end());
        let mut notes = Vec::new();
        let mut check = |what: &str, value: f64, camera: Result<Camera>| {
            let hfov = camera.map_or(f64::NAN, |c| c.hfov_deg());
            if !PLAUSIBLE_HFOV_DEG.contains(&hfov) {
                notes.push(format!(
                    "the EXIF {what} of {value} mm gives a {hfov:.1}° field of view, outside \
                     {lo}°–{hi}°: ignored as damaged metadata"
                ));
            }
        };
        if let (Some(f), Some(s)) = (usable(focal_mm), model.and_then(sensor_width_mm)) {
            check("focal length", f, Camera::from_focal_mm(width, height, f, s));
        }
        if let Some(f35) = usable(f35_mm) {
            check(
                "35 mm-equivalent focal length",
                f35,
                Camera::from_35mm_equivalent(width, height, f35),
            );
        }
        notes
    }

    /// Horizontal field of view, degrees, edge to edge of the image.
    pub fn hfov_deg(&self) -> f64 {
        let left = (self.cx + 0.5) / self.fx;
        let right = (self.width as f64 - 0.5 - self.cx) / self.fx;
        (libm::atan(left) + libm::atan(right)).to_degrees()
    }

    /// The same camera for the image resized (anisotropically if need be) to
    /// `new_width × new_height`.
    ///
    /// Pixel *edges* scale, so with `s = new_width / width`:
    /// `fx' = s·fx`, `cx' = s·(cx + 0.5) − 0.5` (likewise for y).
    pub fn scaled(&self, new_width: u32, new_height: u32) -> Result<Camera> {
        self.validate()?;
        check_size(new_width, new_height)?;
        let sx = new_width as f64 / self.width as f64;
        let sy = new_height as f64 / self.height as f64;
        Camera::new(
            new_width,
            new_height,
            self.fx * sx,
            self.fy * sy,
            sx * (self.cx + 0.5) - 0.5,
            sy * (self.cy + 0.5) - 0.5,
        )
    }

    /// The same camera for the crop whose top-left pixel is `(x0, y0)` of
    /// this image and whose size is `width × height`; the crop must lie
    /// inside the image. Focal lengths are unchanged, `cx' = cx − x0`.
    pub fn cropped(&self, x0: u32, y0: u32, width: u32, height: u32) -> Result<Camera> {
        self.validate()?;
        check_size(width, height)?;
        if x0 as u64 + width as u64 > self.width as u64
            || y0 as u64 + height as u64 > self.height as u64
        {
            return Err(Error::bad_input(
                "crop",
                format!(
                    "{width}×{height} at ({x0}, {y0}) does not fit in the {}×{} image",
                    self.width, self.height
                ),
            ));
        }
        Camera::new(width, height, self.fx, self.fy, self.cx - x0 as f64, self.cy - y0 as f64)
    }

    /// Pixel of a camera-frame point (metres or any unit), or `None` when the
    /// point is not strictly in front of the camera (`z ≤ 0`) or the result is
    /// not finite. The pixel may lie outside the image.
    pub fn project(&self, p_cam: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = p_cam;
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        let px = [self.fx * x / z + self.cx, self.fy * y / z + self.cy];
        (px[0].is_finite() && px[1].is_finite()).then_some(px)
    }

    /// Normalized image coordinates `((x − cx)/fx, (y − cy)/fy)` of a pixel:
    /// the camera-frame ray through it at depth `z = 1`.
    pub fn normalize(&self, px: [f64; 2]) -> [f64; 2] {
        [(px[0] - self.cx) / self.fx, (px[1] - self.cy) / self.fy]
    }

    /// Unit-length camera-frame direction of the ray through pixel `px`
    /// (z > 0).
    pub fn unproject_ray(&self, px: [f64; 2]) -> [f64; 3] {
        let [u, v] = self.normalize(px);
        let n = (u * u + v * v + 1.0).sqrt();
        [u / n, v / n, 1.0 / n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn brighton_exif_gives_sensor_width_focal() {
        let (cam, src) =
            Camera::from_exif(4000, 2250, Some(3.61), Some(20.0), Some("FC300S")).unwrap();
        assert_eq!(src, IntrinsicsSource::SensorWidth);
        assert!(close(cam.fx, 3.61 / 6.17 * 4000.0, 1e-9), "{}", cam.fx);
        assert!(close(cam.fx, 2340.0, 1.0));
        assert_eq!(cam.fx, cam.fy);
        assert_eq!((cam.cx, cam.cy), (1999.5, 1124.5));
    }

    #[test]
    fn exif_precedence_falls_back_in_order() {
        let (cam, src) =
            Camera::from_exif(4000, 2250, Some(3.61), Some(20.0), Some("unknown")).unwrap();
        assert_eq!(src, IntrinsicsSource::Equivalent35mm);
        assert!(close(cam.fx, 2222.22, 0.01), "{}", cam.fx);
        let (_, src) = Camera::from_exif(4000, 2250, None, Some(20.0), Some("FC300S")).unwrap();
        assert_eq!(src, IntrinsicsSource::Equivalent35mm);
        let (cam, src) = Camera::from_exif(4000, 3000, Some(f64::NAN), Some(0.0), None).unwrap();
        assert_eq!(src, IntrinsicsSource::DefaultFov);
        // 24 mm equivalent on a 36 mm width.
        assert!(close(cam.fx, 24.0 / 36.0 * 4000.0, 1e-6), "{}", cam.fx);
        assert!(Camera::from_exif(0, 3000, None, None, None).is_err());
    }

    #[test]
    fn absurd_exif_focal_lengths_are_ignored_and_named() {
        let tiny = 1.0 / 4_294_967_295.0;
        let (cam, src) =
            Camera::from_exif(4000, 2250, Some(tiny), Some(20.0), Some("FC300S")).unwrap();
        assert_eq!(src, IntrinsicsSource::Equivalent35mm);
        assert!(close(cam.fx, 20.0 / 36.0 * 4000.0, 1e-6), "{}", cam.fx);
        let notes =
            Camera::implausible_exif_focal(4000, 2250, Some(tiny), Some(20.0), Some("FC300S"));
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(
            notes[0].contains("focal length of 0.0000000002") && notes[0].contains("180.0°"),
            "{}",
            notes[0]
        );
        // A 65 535 mm equivalent (0.03° wide) falls back to the default field of view.
        let (_, src) = Camera::from_exif(4000, 2250, None, Some(65_535.0), None).unwrap();
        assert_eq!(src, IntrinsicsSource::DefaultFov);
        assert_eq!(Camera::implausible_exif_focal(4000, 2250, None, Some(65_535.0), None).len(), 1);
        // Brighton's own values are plausible and give no note.
        assert!(Camera::implausible_exif_focal(4000, 2250, Some(3.61), Some(20.0), Some("FC300S"))
            .is_empty());
    }

    #[test]
    fn sensor_table_lookup_is_tolerant() {
        assert_eq!(sensor_width_mm("FC300S"), Some(6.17));
        assert_eq!(sensor_width_mm(" fc6310\0"), Some(13.2));
        assert_eq!(sensor_width_mm("L1D-20c"), Some(13.2));
        assert_eq!(sensor_width_mm("Canon EOS"), None);
        assert_eq!(sensor_width_mm(""), None);
    }

    #[test]
    fn hfov_round_trips_through_edges() {
        let cam = Camera::from_hfov(1000, 500, 90.0).unwrap();
        assert!(close(cam.fx, 500.0, 1e-9));
        // The left edge of the image (-0.5) is 45° off axis.
        let ray = cam.unproject_ray([-0.5, cam.cy]);
        assert!(close(libm::atan2(-ray[0], ray[2]).to_degrees(), 45.0, 1e-9));
        assert!(Camera::from_hfov(1000, 500, 180.0).is_err());
        assert!(Camera::from_hfov(1000, 500, -1.0).is_err());
    }

    #[test]
    fn project_unproject_round_trip() {
        let cam = Camera::new(640, 480, 500.0, 510.0, 320.5, 239.0).unwrap();
        let p = [0.3, -0.2, 2.0];
        let px = cam.project(p).unwrap();
        let r = cam.unproject_ray(px);
        let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        for i in 0..3 {
            assert!(close(r[i], p[i] / n, 1e-12));
        }
        assert_eq!(cam.project([1.0, 1.0, 0.0]), None);
        assert_eq!(cam.project([1.0, 1.0, -1.0]), None);
        assert_eq!(cam.project([1.0, 1.0, f64::NAN]), None);
    }

    #[test]
    fn scaling_keeps_the_image_centre_and_the_field_of_view() {
        let cam = Camera::from_hfov(4000, 2250, 80.0).unwrap();
        let small = cam.scaled(500, 281).unwrap();
        assert!(close(small.cx, 249.5, 1e-12));
        assert!(close(small.cy, 140.0, 1e-12));
        // The same ray hits corresponding pixel edges.
        let edge = cam.normalize([-0.5, -0.5]);
        let edge_small = small.normalize([-0.5, -0.5]);
        assert!(close(edge[0], edge_small[0], 1e-12));
        // A point's pixel scales about the image corner (-0.5, -0.5).
        let p = [0.4, 0.1, 3.0];
        let a = cam.project(p).unwrap();
        let b = small.project(p).unwrap();
        assert!(close((a[0] + 0.5) * 500.0 / 4000.0 - 0.5, b[0], 1e-9));
        assert!(close((a[1] + 0.5) * 281.0 / 2250.0 - 0.5, b[1], 1e-9));
        assert!(cam.scaled(0, 10).is_err());
    }

    #[test]
    fn cropping_shifts_the_principal_point() {
        let cam = Camera::from_hfov(4000, 2250, 80.0).unwrap();
        let c = cam.cropped(875, 0, 2250, 2250).unwrap();
        assert!(close(c.cx, 1124.5, 1e-12));
        assert!(close(c.cy, 1124.5, 1e-12));
        assert_eq!(c.fx, cam.fx);
        assert!(cam.cropped(2000, 0, 2250, 2250).is_err());
    }

    #[test]
    fn invalid_intrinsics_are_rejected() {
        assert!(Camera::new(10, 10, 0.0, 1.0, 0.0, 0.0).is_err());
        assert!(Camera::new(10, 10, 1.0, f64::INFINITY, 0.0, 0.0).is_err());
        assert!(Camera::new(10, 10, 1.0, 1.0, f64::NAN, 0.0).is_err());
        assert!(Camera::new(10, MAX_IMAGE_SIDE_PX + 1, 1.0, 1.0, 0.0, 0.0).is_err());
        assert!(Camera::from_focal_mm(10, 10, 3.0, 0.0).is_err());
        assert!(Camera::from_35mm_equivalent(10, 10, -20.0).is_err());
    }
}

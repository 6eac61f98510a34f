//! What the photo itself says: its camera and lens, its recorded altitude,
//! gimbal pitch and yaw, and the rotations to try.

use crate::error::{Error, Result, ResultExt};
use crate::imagery::camera::{Camera, IntrinsicsSource};
use crate::imagery::lens::{Distortion, Lens};
use crate::imagery::photo::{Photo, PhotoMetadata};

use super::options::{RotationSearch, ViewOptions, DEFAULT_ROTATION_STEPS};

/// Gimbal pitch (degrees, −90 = nadir) within this of nadir lets relative
/// altitude ÷ focal length stand for the photo's ground sample distance.
pub const NADIR_PITCH_TOLERANCE_DEG: f64 = 20.0;

/// A DJI gimbal pitch within this of −90° (degrees) lets the pose be solved
/// as a nadir camera ([`crate::geometry::pnp::nadir`]): the tilt it ignores moves the
/// centre by at most height · tan(3°) ≈ 2 m at 40 m. Gimbals hold their
/// commanded pitch to well under a degree.
pub const NADIR_SOLVER_TOLERANCE_DEG: f64 = 3.0;

/// Largest DJI relative altitude (metres above the take-off point) taken as
/// a fact about the photo. DJI firmware limits flight to 500 m above take-off
/// and small-UAS rules to 120 m, so a larger value is a damaged or hostile
/// tag: it is ignored (no scale prior, no height prior or veto), as for a
/// photo without altitude. Taken at its word, the parser's bound of 100 km
/// would ask for the most covering crops per view and veto every fix.
pub const MAX_RELATIVE_ALTITUDE_M: f64 = 1000.0;

/// Largest relative difference between a DJI `DewarpData` focal length and
/// the EXIF estimate ([`Camera::from_exif`]) for the calibration to be used:
/// the estimate is within 5 % for a known sensor (35 mm-equivalent reading),
/// while a photo resized after capture is off by its resize factor.
pub const DEWARP_FOCAL_TOLERANCE: f64 = 0.15;

/// The lens of a photo (its metadata `md`, in the displayed orientation)
/// whose DJI XMP carries a `DewarpData` calibration
/// ([`crate::imagery::photo::DjiXmp::dewarp_data`]): its K (principal point from the
/// photo centre) and OpenCV coefficients, checked by [`Lens::new`].
///
/// `Ok(None)` without such a calibration. `Err(note)` — a sentence saying
/// why it was ignored — when `DewarpFlag` says the pixels are already
/// dewarped, when the photo is stored turned (EXIF orientation ≠ 1), when
/// its focal length is not within [`DEWARP_FOCAL_TOLERANCE`] of the EXIF
/// estimate `exif` (unless that is only the default field of view), or when
/// the model does not fit the photo.
pub fn dji_lens(
    md: &PhotoMetadata,
    exif: &Camera,
    source: IntrinsicsSource,
) -> std::result::Result<Option<Lens>, String> {
    let Some(dji) = md.dji.as_ref() else { return Ok(None) };
    let Some(v) = dji.dewarp_data else { return Ok(None) };
    if dji.dewarp_flag == Some(1.0) {
        return Err(
            "DewarpData ignored: DewarpFlag says the camera already dewarped the pixels".into()
        );
    }
    if md.orientation != 1 {
        return Err(format!(
            "DewarpData ignored: the photo is stored turned (EXIF orientation {}), the calibration is of the sensor's rows and columns",
            md.orientation
        ));
    }
    let [fx, fy, dx, dy, k1, k2, p1, p2, k3] = v;
    if source != IntrinsicsSource::DefaultFov {
        let ratio = fx / exif.fx;
        if !((1.0 - DEWARP_FOCAL_TOLERANCE)..=(1.0 + DEWARP_FOCAL_TOLERANCE)).contains(&ratio) {
            return Err(format!(
                "DewarpData ignored: its focal length {fx:.1} px is {ratio:.2}× the EXIF one ({:.1} px), so it is not of this image's size (a resized photo?)",
                exif.fx
            ));
        }
    }
    let (w, h) = (exif.width, exif.height);
    let camera =
        Camera::new(w, h, fx, fy, (f64::from(w) - 1.0) / 2.0 + dx, (f64::from(h) - 1.0) / 2.0 + dy)
            .map_err(|e| format!("DewarpData ignored: {e}"))?;
    let distortion = Distortion { k1, k2, p1, p2, k3, ..Distortion::default() };
    Lens::new(camera, distortion).map(Some).map_err(|e| format!("DewarpData ignored: {e}"))
}

/// The photo's DJI relative altitude, metres, when finite, positive and at
/// most [`MAX_RELATIVE_ALTITUDE_M`].
pub fn relative_altitude_m(photo: &Photo) -> Option<f64> {
    relative_altitude_of(&photo.metadata)
}

/// [`relative_altitude_m`] from the metadata alone.
pub fn relative_altitude_of(md: &PhotoMetadata) -> Option<f64> {
    md.dji?
        .relative_altitude_m
        .filter(|a| a.is_finite() && *a > 0.0 && *a <= MAX_RELATIVE_ALTITUDE_M)
}

/// Ground metres per photo pixel of a nadir photo: DJI relative altitude ÷
/// focal length in pixels, when the photo has a [`relative_altitude_m`]
/// above 1 m and its gimbal is within [`NADIR_PITCH_TOLERANCE_DEG`] of nadir
/// (or reports no pitch).
pub fn scale_prior_m(photo: &Photo, camera: &Camera) -> Option<f64> {
    scale_prior_of(&photo.metadata, camera)
}

/// [`scale_prior_m`] from the metadata alone.
pub fn scale_prior_of(md: &PhotoMetadata, camera: &Camera) -> Option<f64> {
    let dji = md.dji?;
    let alt = relative_altitude_of(md).filter(|a| *a > 1.0)?;
    if let Some(p) = dji.gimbal_pitch_deg {
        if (p + 90.0).abs() > NADIR_PITCH_TOLERANCE_DEG {
            return None;
        }
    }
    Some(alt / camera.fx)
}

/// The short side of a nadir photo's ground footprint, metres: its
/// [`scale_prior_of`] (from the EXIF intrinsics, [`Camera::from_exif`]) times
/// its shorter side in pixels. `None` without a usable altitude or for a
/// photo not looking down. Used to choose a region's tile side
/// ([`crate::region::tile_side`]).
pub fn footprint_short_side_m(md: &PhotoMetadata) -> Option<f64> {
    let (w, h) = (md.width, md.height);
    let (camera, _) =
        Camera::from_exif(w, h, md.focal_length_mm, md.focal_35mm_mm, md.model.as_deref()).ok()?;
    scale_prior_of(md, &camera).map(|gsd| gsd * f64::from(w.min(h)))
}

/// True when the photo's DJI gimbal pitch is within
/// [`NADIR_SOLVER_TOLERANCE_DEG`] of straight down.
pub fn is_nadir(photo: &Photo) -> bool {
    photo
        .metadata
        .dji
        .and_then(|d| d.gimbal_pitch_deg)
        .is_some_and(|p| (p + 90.0).abs() <= NADIR_SOLVER_TOLERANCE_DEG)
}

/// The photo's DJI gimbal yaw (else flight yaw), degrees, when finite.
pub(super) fn yaw_deg(photo: &Photo) -> Option<f64> {
    photo.metadata.dji.and_then(|d| d.gimbal_yaw_deg.or(d.flight_yaw_deg)).filter(|y| y.is_finite())
}

/// Rotations (degrees) of the rotation search for `photo`.
pub fn rotations(photo: &Photo, search: RotationSearch) -> Vec<f64> {
    let steps =
        |n: u32| (0..n.max(1)).map(|k| 360.0 * f64::from(k) / f64::from(n.max(1))).collect();
    match search {
        RotationSearch::Steps(n) => steps(n),
        RotationSearch::Auto => {
            match yaw_deg(photo) {
                // Image-up points to azimuth y (clockwise from north), so north lies y
                // counter-clockwise of it on screen: turning the photo clockwise by y
                // (a positive View rotation) puts north up.
                Some(y) if y.is_finite() => vec![wrap(y), wrap(y + 180.0)],
                _ => steps(DEFAULT_ROTATION_STEPS),
            }
        }
    }
}

pub(super) fn wrap(deg: f64) -> f64 {
    let d = deg % 360.0;
    if d < 0.0 {
        d + 360.0
    } else {
        d
    }
}

/// How the photo is seen, derived once per photo: its camera, where the
/// intrinsics came from, and the scale prior (metres per photo pixel) when
/// used.
#[derive(Clone, Copy, Debug)]
pub(super) struct PhotoGeometry {
    pub(super) camera: Camera,
    pub(super) intrinsics: IntrinsicsSource,
    pub(super) lens: Option<Lens>,
    pub(super) photo_gsd_m: Option<f64>,
}

/// The photo's camera and lens: the given intrinsics (and distortion),
/// else the DJI `DewarpData` calibration where [`dji_lens`] accepts it,
/// else the EXIF estimate; with a note for each calibration or EXIF focal
/// length that was ignored.
pub(super) fn camera_of(
    photo: &Photo,
    opts: &ViewOptions,
) -> Result<(Camera, IntrinsicsSource, Option<Lens>, Vec<String>)> {
    let md = &photo.metadata;
    let (w, h) = photo.image.dimensions();
    match (opts.intrinsics, opts.distortion) {
        (Some([fx, fy, cx, cy]), distortion) => {
            let camera = Camera::new(w, h, fx, fy, cx, cy).context("given intrinsics")?;
            let lens = distortion
                .filter(|d| !d.is_identity())
                .map(|d| Lens::new(camera, d))
                .transpose()
                .context("given distortion")?;
            Ok((camera, IntrinsicsSource::Given, lens, Vec::new()))
        }
        (None, Some(_)) => Err(Error::bad_input(
            "given distortion",
            "distortion coefficients belong to a calibrated K: give the intrinsics too",
        )),
        (None, None) => {
            let (focal, f35, model) = (md.focal_length_mm, md.focal_35mm_mm, md.model.as_deref());
            let (exif, source) = Camera::from_exif(w, h, focal, f35, model)?;
            let mut notes = Camera::implausible_exif_focal(w, h, focal, f35, model);
            if !opts.dewarp {
                return Ok((exif, source, None, notes));
            }
            match dji_lens(md, &exif, source) {
                Ok(Some(lens)) => {
                    Ok((lens.camera, IntrinsicsSource::DjiDewarpData, Some(lens), notes))
                }
                Ok(None) => Ok((exif, source, None, notes)),
                Err(why) => {
                    notes.push(why);
                    Ok((exif, source, None, notes))
                }
            }
        }
    }
}

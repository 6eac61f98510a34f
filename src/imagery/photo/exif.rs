//! EXIF tags of a photo: orientation, camera, focal lengths and the GPS fix
//! (degrees/minutes/seconds rationals).

use super::dji_xmp::MAX_ABS_ALTITUDE_M;

/// Largest EXIF (TIFF) block parsed, in bytes (1 MiB). A JPEG APP1 segment
/// holds at most 65 533 bytes; larger PNG eXIf chunks are ignored with a note.
pub const MAX_EXIF_BYTES: usize = 1024 * 1024;

/// Longest EXIF text value kept (make, model, date), in bytes.
pub const MAX_EXIF_TEXT_BYTES: usize = 256;

/// Largest accepted focal length (EXIF FocalLength or the 35 mm equivalent),
/// in millimetres; larger values are treated as corrupt.
pub const MAX_FOCAL_LENGTH_MM: f64 = 10_000.0;

/// A GNSS fix from EXIF GPS tags (WGS84).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct GpsFix {
    /// Latitude in degrees, north positive, in [−90, 90].
    pub lat_deg: f64,
    /// Longitude in degrees, east positive, in [−180, 180].
    pub lon_deg: f64,
    /// EXIF GPSAltitude in metres, negative when GPSAltitudeRef says "below
    /// sea level"; the reference surface is whatever the receiver used
    /// (usually the ellipsoid or the geoid, the tag does not say).
    pub altitude_m: Option<f64>,
}

pub(super) fn parse_exif(block: &[u8], notes: &mut Vec<String>) -> Option<exif::Exif> {
    if block.len() > MAX_EXIF_BYTES {
        notes.push(format!(
            "EXIF block of {} bytes is over the {MAX_EXIF_BYTES}-byte limit and was ignored",
            block.len()
        ));
        return None;
    }
    let mut reader = exif::Reader::new();
    reader.continue_on_error(true);
    match reader.read_raw(block.to_vec()) {
        Ok(e) => Some(e),
        Err(exif::Error::PartialResult(partial)) => {
            let (e, errors) = partial.into_inner();
            for err in errors {
                notes.push(format!("EXIF partly unreadable: {err}"));
            }
            Some(e)
        }
        Err(err) => {
            notes.push(format!("EXIF unreadable, ignored: {err}"));
            None
        }
    }
}

#[derive(Debug)]
pub(super) struct ExifTags {
    pub(super) orientation: u16,
    pub(super) gps: Option<GpsFix>,
    pub(super) focal_length_mm: Option<f64>,
    pub(super) focal_35mm_mm: Option<f64>,
    pub(super) make: Option<String>,
    pub(super) model: Option<String>,
    pub(super) datetime_original: Option<String>,
}

impl Default for ExifTags {
    fn default() -> Self {
        ExifTags {
            orientation: 1,
            gps: None,
            focal_length_mm: None,
            focal_35mm_mm: None,
            make: None,
            model: None,
            datetime_original: None,
        }
    }
}

pub(super) fn exif_tags(e: &exif::Exif, notes: &mut Vec<String>) -> ExifTags {
    use exif::{In, Tag, Value};
    let field = |tag: Tag| e.get_field(tag, In::PRIMARY).map(|f| &f.value);
    let text = |tag: Tag| match field(tag) {
        Some(Value::Ascii(parts)) => parts.first().and_then(|p| exif_text(p)),
        _ => None,
    };
    let first_rational = |tag: Tag| match field(tag) {
        Some(Value::Rational(r)) => r.first().and_then(|r| rational(r.num, r.denom)),
        _ => None,
    };
    let orientation = match field(Tag::Orientation).and_then(|v| v.get_uint(0)) {
        None => 1,
        Some(o @ 1..=8) => o as u16,
        Some(o) => {
            notes.push(format!("EXIF Orientation {o} is not in 1..=8; treated as 1"));
            1
        }
    };
    let focal = |v: Option<f64>, name: &str, notes: &mut Vec<String>| match v {
        Some(f) if f > 0.0 && f <= MAX_FOCAL_LENGTH_MM => Some(f),
        Some(f) => {
            if f != 0.0 {
                notes.push(format!("EXIF {name} {f} mm is out of range; ignored"));
            }
            None
        }
        None => None,
    };
    let focal_length_mm = focal(first_rational(Tag::FocalLength), "FocalLength", notes);
    let focal_35mm_mm = focal(
        field(Tag::FocalLengthIn35mmFilm).and_then(|v| v.get_uint(0)).map(f64::from),
        "FocalLengthIn35mmFilm",
        notes,
    );
    let gps = gps_fix(e, notes);
    ExifTags {
        orientation,
        gps,
        focal_length_mm,
        focal_35mm_mm,
        make: text(Tag::Make),
        model: text(Tag::Model),
        datetime_original: text(Tag::DateTimeOriginal),
    }
}

fn exif_text(raw: &[u8]) -> Option<String> {
    let raw = raw.get(..MAX_EXIF_TEXT_BYTES).unwrap_or(raw);
    let s = String::from_utf8_lossy(raw);
    let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    (!s.is_empty()).then(|| s.to_string())
}

/// `num / denom`, `None` for a zero denominator.
fn rational(num: u32, denom: u32) -> Option<f64> {
    (denom != 0).then(|| f64::from(num) / f64::from(denom))
}

/// One signed coordinate from EXIF degrees/minutes/seconds rationals
/// `(num, denom)` and a hemisphere reference, and a note when it is not in
/// the standard form. Minutes and seconds must lie in [0, 60); the result
/// must not exceed `max_deg` in magnitude. `Err` says why the value was
/// refused.
///
/// EXIF requires three rationals (degrees, minutes, seconds). Fewer are read
/// with the missing ones as 0 only when the last one given has a fraction
/// (`4684260/100000` alone is 46.8426°, decimal degrees as some writers store
/// them): its unit is certain and its precision is stated by the writer, so
/// the value is kept, with a note that says how it was read. When the last
/// one given is whole (`46/1` alone, or `46/1, 50/1`) the record cannot be
/// told from one whose minutes or seconds were dropped, and the position
/// could be up to 1° (111 km) or 1′ (1.85 km) off — far outside any photo's
/// footprint — so it is refused rather than reported as a fix.
fn dms_coordinate(
    dms: &[(u32, u32)],
    hemisphere: Option<u8>,
    positive: u8,
    negative: u8,
    max_deg: f64,
) -> std::result::Result<(f64, Option<String>), String> {
    if dms.is_empty() || dms.len() > 3 {
        return Err(format!("has {} components, not 1 to 3", dms.len()));
    }
    let note = match dms {
        [.., (num, denom)] if dms.len() < 3 => {
            let unit = if dms.len() == 1 { "degrees" } else { "minutes" };
            if *denom != 0 && num % denom == 0 {
                return Err(format!(
                    "has {} of the 3 rationals (degrees, minutes, seconds) and whole {unit}: \
                     the rest may have been dropped, up to 1 {} off",
                    dms.len(),
                    if dms.len() == 1 { "degree (111 km)" } else { "minute (1.85 km)" }
                ));
            }
            Some(format!(
                "has {} of the 3 rationals (degrees, minutes, seconds); read as decimal {unit}",
                dms.len()
            ))
        }
        _ => None,
    };
    let mut parts = [0.0f64; 3];
    for (slot, &(num, denom)) in parts.iter_mut().zip(dms) {
        *slot =
            rational(num, denom).ok_or_else(|| format!("{num}/{denom} has a zero denominator"))?;
    }
    let [deg, min, sec] = parts;
    if !(0.0..60.0).contains(&min) || !(0.0..60.0).contains(&sec) {
        return Err(format!("minutes {min} or seconds {sec} are not in [0, 60)"));
    }
    let value = deg + min / 60.0 + sec / 3600.0;
    if value > max_deg {
        return Err(format!("{value} degrees is more than {max_deg}"));
    }
    match hemisphere.map(|h| h.to_ascii_uppercase()) {
        Some(h) if h == positive => Ok((value, note)),
        Some(h) if h == negative => Ok((-value, note)),
        Some(h) => Err(format!(
            "reference {:?} is not {} or {}",
            h as char, positive as char, negative as char
        )),
        None => Err("has no hemisphere reference".into()),
    }
}

fn gps_fix(e: &exif::Exif, notes: &mut Vec<String>) -> Option<GpsFix> {
    use exif::{In, Tag, Value};
    let field = |tag: Tag| e.get_field(tag, In::PRIMARY).map(|f| &f.value);
    let rationals = |tag: Tag| match field(tag) {
        Some(Value::Rational(r)) => Some(r.iter().map(|r| (r.num, r.denom)).collect::<Vec<_>>()),
        _ => None,
    };
    let reference = |tag: Tag| match field(tag) {
        Some(Value::Ascii(parts)) => parts.first().and_then(|p| p.first().copied()),
        _ => None,
    };
    let (lat, lon) = match (rationals(Tag::GPSLatitude), rationals(Tag::GPSLongitude)) {
        (None, None) => return None,
        (Some(lat), Some(lon)) => (lat, lon),
        _ => {
            notes.push("EXIF GPS has only one of latitude and longitude; ignored".into());
            return None;
        }
    };
    if let Some(b'V' | b'v') = reference(Tag::GPSStatus) {
        notes.push("EXIF GPSStatus is V (measurement void); GPS ignored".into());
        return None;
    }
    let (lat, lat_note) = dms_coordinate(&lat, reference(Tag::GPSLatitudeRef), b'N', b'S', 90.0)
        .map_err(|why| notes.push(format!("EXIF GPSLatitude {why}; GPS ignored")))
        .ok()?;
    let (lon, lon_note) = dms_coordinate(&lon, reference(Tag::GPSLongitudeRef), b'E', b'W', 180.0)
        .map_err(|why| notes.push(format!("EXIF GPSLongitude {why}; GPS ignored")))
        .ok()?;
    notes.extend(lat_note.map(|n| format!("EXIF GPSLatitude {n}")));
    notes.extend(lon_note.map(|n| format!("EXIF GPSLongitude {n}")));
    if lat == 0.0 && lon == 0.0 {
        notes.push("EXIF GPS is exactly 0, 0 (the usual 'no fix' placeholder); ignored".into());
        return None;
    }
    let altitude_m = match rationals(Tag::GPSAltitude).as_deref() {
        None | Some([]) => None,
        Some(&[(num, denom), ..]) => {
            let sign = match field(Tag::GPSAltitudeRef).and_then(|v| v.get_uint(0)) {
                None | Some(0) => Some(1.0),
                Some(1) => Some(-1.0),
                Some(r) => {
                    notes.push(format!("EXIF GPSAltitudeRef {r} is not 0 or 1; altitude ignored"));
                    None
                }
            };
            match (sign, rational(num, denom)) {
                (Some(s), Some(a)) if a <= MAX_ABS_ALTITUDE_M => Some(s * a),
                (Some(_), _) => {
                    notes.push(format!("EXIF GPSAltitude {num}/{denom} is invalid; ignored"));
                    None
                }
                (None, _) => None,
            }
        }
    };
    Some(GpsFix { lat_deg: lat, lon_deg: lon, altitude_m })
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dms_closed_form_and_hemispheres() {
        let v = dms_coordinate(&[(46, 1), (50, 1), (3375, 100)], Some(b'N'), b'N', b'S', 90.0);
        let (v, note) = v.unwrap();
        assert!((v - (46.0 + 50.0 / 60.0 + 33.75 / 3600.0)).abs() < 1e-12 && note.is_none());
        let v = dms_coordinate(&[(91, 1), (59, 1), (0, 1)], Some(b'W'), b'E', b'W', 180.0);
        assert!((v.unwrap().0 + (91.0 + 59.0 / 60.0)).abs() < 1e-12);
        let v = dms_coordinate(&[(4_684_260, 100_000)], Some(b's'), b'N', b'S', 90.0);
        let (v, note) = v.unwrap();
        assert!((v + 46.8426).abs() < 1e-12);
        assert!(note.unwrap().contains("read as decimal degrees"));
        let v = dms_coordinate(&[(46, 1), (5055, 100)], Some(b'N'), b'N', b'S', 90.0);
        let (v, note) = v.unwrap();
        assert!((v - (46.0 + 50.55 / 60.0)).abs() < 1e-12);
        assert!(note.unwrap().contains("read as decimal minutes"));
    }

    #[test]
    fn dms_refuses_bad_values() {
        let bad = |dms: &[(u32, u32)], h: Option<u8>| {
            dms_coordinate(dms, h, b'N', b'S', 90.0).unwrap_err()
        };
        assert!(bad(&[(46, 0), (0, 1), (0, 1)], Some(b'N')).contains("zero denominator"));
        assert!(bad(&[(91, 1), (0, 1), (0, 1)], Some(b'N')).contains("more than 90"));
        assert!(bad(&[(90, 1), (0, 1), (1, 1)], Some(b'N')).contains("more than 90"));
        assert!(bad(&[(46, 1), (60, 1), (0, 1)], Some(b'N')).contains("[0, 60)"));
        assert!(bad(&[(46, 1), (0, 1), (0, 1)], Some(b'E')).contains("not N or S"));
        assert!(bad(&[(46, 1), (0, 1), (0, 1)], None).contains("no hemisphere"));
        assert!(bad(&[], Some(b'N')).contains("components"));
        assert!(bad(&[(46, 1)], Some(b'N')).contains("whole degrees"));
        assert!(bad(&[(4_600_000, 100_000)], Some(b'N')).contains("111 km"));
        assert!(bad(&[(46, 1), (50, 1)], Some(b'N')).contains("whole minutes"));
    }
}

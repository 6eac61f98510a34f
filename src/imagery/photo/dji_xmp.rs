//! DJI's flight record in a photo's XMP packet (`drone-dji:` attitude,
//! altitudes and lens calibration).

/// Largest XMP packet parsed, in bytes (1 MiB). A JPEG APP1 segment holds at
/// most 65 533 bytes; larger PNG iTXt packets are ignored with a note.
pub const MAX_XMP_BYTES: usize = 1024 * 1024;

/// Longest DJI XMP value read, in bytes: DJI writes `+40.10`-style decimals;
/// anything longer is not a number this module accepts.
pub const MAX_XMP_VALUE_BYTES: usize = 64;

/// Longest DJI XMP `DewarpData` value read, in bytes: a date and nine
/// decimals (about 180 bytes as DJI writes them).
pub const MAX_XMP_DEWARP_BYTES: usize = 512;

/// Largest accepted magnitude of a DJI XMP angle, in degrees. DJI writes
/// yaw in (−180, 180] and pitch/roll in [−90, 90]; a full turn of slack
/// tolerates other writers, larger values are treated as corrupt.
pub const MAX_ABS_ANGLE_DEG: f64 = 360.0;

/// Largest accepted magnitude of an altitude (EXIF GPSAltitude, DJI XMP
/// relative/absolute altitude), in metres: 100 km, far above any UAV.
pub const MAX_ABS_ALTITUDE_M: f64 = 100_000.0;

/// DJI's flight record from the `drone-dji:` XMP namespace. Angles are in
/// degrees as DJI writes them: yaw clockwise from north, pitch −90 = nadir.
/// Each field is `None` when absent or not a finite number in range.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct DjiXmp {
    /// `RelativeAltitude`: height above the take-off point, metres.
    pub relative_altitude_m: Option<f64>,
    /// `AbsoluteAltitude`: barometric/GNSS altitude, metres (rough).
    pub absolute_altitude_m: Option<f64>,
    /// `GimbalYawDegree`.
    pub gimbal_yaw_deg: Option<f64>,
    /// `GimbalPitchDegree`.
    pub gimbal_pitch_deg: Option<f64>,
    /// `GimbalRollDegree`.
    pub gimbal_roll_deg: Option<f64>,
    /// `FlightYawDegree`.
    pub flight_yaw_deg: Option<f64>,
    /// `FlightPitchDegree`.
    pub flight_pitch_deg: Option<f64>,
    /// `FlightRollDegree`.
    pub flight_roll_deg: Option<f64>,
    /// `DewarpData`: the lens calibration DJI stores with the photo, without
    /// its date prefix — `fx, fy, cx, cy, k1, k2, p1, p2, k3`: focal lengths
    /// and principal point in pixels of the full-resolution photo, the
    /// principal point measured from the photo centre, then OpenCV's
    /// distortion coefficients. `None` unless all nine are finite numbers
    /// with positive focal lengths.
    pub dewarp_data: Option<[f64; 9]>,
    /// `DewarpFlag`: 1 when the camera has already dewarped the pixels (the
    /// `DewarpData` then describes the lens, not the image), 0 when not.
    pub dewarp_flag: Option<f64>,
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    let (&first, rest) = needle.split_first()?;
    let mut from = 0;
    while let Some(off) = haystack.get(from..)?.iter().position(|&b| b == first) {
        let at = from + off;
        if haystack.get(at + 1..at + needle.len()) == Some(rest) {
            return Some(at);
        }
        from = at + 1;
    }
    None
}

/// The DJI flight record in an XMP packet: the text between `<x:xmpmeta` and
/// `</x:xmpmeta>` (or the whole packet when those are missing), searched for
/// `drone-dji:` values in attribute form (`drone-dji:RelativeAltitude="+40.10"`)
/// and element form (`<drone-dji:GimbalYawDegree>-132.3</drone-dji:GimbalYawDegree>`).
/// Values are decimal numbers with optional sign and surrounding whitespace;
/// non-finite or out-of-range values count as absent. `None` when no value is
/// found. Work is linear in the packet length.
pub fn parse_dji_xmp(xmp: &[u8]) -> Option<DjiXmp> {
    let xmp = xmp.get(..MAX_XMP_BYTES).unwrap_or(xmp);
    let body = match find(xmp, b"<x:xmpmeta") {
        Some(start) => {
            let tail = xmp.get(start..).unwrap_or_default();
            match find(tail, b"</x:xmpmeta>") {
                Some(end) => tail.get(..end).unwrap_or(tail),
                None => tail,
            }
        }
        None => xmp,
    };
    let angle = |name: &str| dji_value(body, name, MAX_ABS_ANGLE_DEG);
    let altitude = |name: &str| dji_value(body, name, MAX_ABS_ALTITUDE_M);
    let dji = DjiXmp {
        relative_altitude_m: altitude("RelativeAltitude"),
        absolute_altitude_m: altitude("AbsoluteAltitude"),
        gimbal_yaw_deg: angle("GimbalYawDegree"),
        gimbal_pitch_deg: angle("GimbalPitchDegree"),
        gimbal_roll_deg: angle("GimbalRollDegree"),
        flight_yaw_deg: angle("FlightYawDegree"),
        flight_pitch_deg: angle("FlightPitchDegree"),
        flight_roll_deg: angle("FlightRollDegree"),
        dewarp_data: dewarp_data(body),
        dewarp_flag: dji_value(body, "DewarpFlag", 1.0).filter(|f| *f == 0.0 || *f == 1.0),
    };
    (dji != DjiXmp::default()).then_some(dji)
}

fn dji_value(body: &[u8], name: &str, max_abs: f64) -> Option<f64> {
    first_dji_property(body, name, MAX_XMP_VALUE_BYTES, |text| {
        parse_signed_decimal(text).filter(|v| v.abs() <= max_abs)
    })
}

/// The `DewarpData` calibration (see [`DjiXmp::dewarp_data`]): the first
/// value of that name that is an optional `date;` and nine comma-separated
/// decimals with positive focal lengths.
fn dewarp_data(body: &[u8]) -> Option<[f64; 9]> {
    first_dji_property(body, "DewarpData", MAX_XMP_DEWARP_BYTES, |text| {
        let numbers = text.rsplit(|&b| b == b';').next().unwrap_or(text);
        let parsed: Vec<f64> =
            numbers.split(|&b| b == b',').map(parse_signed_decimal).collect::<Option<_>>()?;
        let v: [f64; 9] = parsed.try_into().ok()?;
        (v[0] > 0.0 && v[1] > 0.0).then_some(v)
    })
}

/// The first `drone-dji:{name}` property (attribute or element, preceded by
/// `<` or whitespace) whose value text, at most `max_bytes` long, `parse`
/// accepts.
fn first_dji_property<T>(
    body: &[u8],
    name: &str,
    max_bytes: usize,
    parse: impl Fn(&[u8]) -> Option<T>,
) -> Option<T> {
    let needle = format!("drone-dji:{name}");
    let needle = needle.as_bytes();
    let mut from = 0;
    while let Some(off) = body.get(from..).and_then(|b| find(b, needle)) {
        let at = from + off;
        from = at + needle.len();
        let before = at.checked_sub(1).and_then(|i| body.get(i)).copied();
        if !matches!(before, Some(b'<') | Some(b' ' | b'\t' | b'\r' | b'\n')) {
            continue;
        }
        if let Some(v) =
            text_after_name(body.get(from..).unwrap_or_default(), max_bytes).and_then(&parse)
        {
            return Some(v);
        }
    }
    None
}

/// The text of a value after a property name: `="v"`, `='v'` or `>v<`,
/// each with optional whitespace, at most `max_bytes` long.
fn text_after_name(rest: &[u8], max_bytes: usize) -> Option<&[u8]> {
    let (&first, after) = rest.split_first()?;
    let (raw, terminator) = if first == b'>' {
        (after, b'<')
    } else {
        let rest = rest.trim_ascii_start().strip_prefix(b"=")?.trim_ascii_start();
        let (&quote, rest) = rest.split_first()?;
        if quote != b'"' && quote != b'\'' {
            return None;
        }
        (rest, quote)
    };
    let window = raw.get(..max_bytes + 1).unwrap_or(raw);
    let end = window.iter().position(|&b| b == terminator)?;
    window.get(..end)
}

/// A decimal number with optional surrounding whitespace and one optional
/// leading `+` or `-` (exponents allowed); `None` for anything else,
/// including `inf` and `NaN`.
fn parse_signed_decimal(text: &[u8]) -> Option<f64> {
    let text = text.trim_ascii();
    let unsigned = text.strip_prefix(b"+").or_else(|| text.strip_prefix(b"-")).unwrap_or(text);
    if !unsigned.first()?.is_ascii_digit() && unsigned.first() != Some(&b'.') {
        return None;
    }
    let v: f64 = std::str::from_utf8(text).ok()?.parse().ok()?;
    v.is_finite().then_some(v)
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dji_xmp_attribute_and_element_forms() {
        let xmp = br#"<?xpacket?><x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:Description
            drone-dji:RelativeAltitude="+40.10" drone-dji:AbsoluteAltitude = '-12.5'
            drone-dji:GimbalRollDegree="+0.00">
            <drone-dji:GimbalYawDegree> -132.3 </drone-dji:GimbalYawDegree>
            <drone-dji:FlightYawDegree>+7</drone-dji:FlightYawDegree>
            </rdf:Description></x:xmpmeta>"#;
        let d = parse_dji_xmp(xmp).unwrap();
        assert_eq!(d.relative_altitude_m, Some(40.10));
        assert_eq!(d.absolute_altitude_m, Some(-12.5));
        assert_eq!(d.gimbal_roll_deg, Some(0.0));
        assert_eq!(d.gimbal_yaw_deg, Some(-132.3));
        assert_eq!(d.flight_yaw_deg, Some(7.0));
        assert_eq!(d.gimbal_pitch_deg, None);
    }

    #[test]
    fn dji_xmp_refuses_garbage_and_out_of_range() {
        let xmp = br#"<x:xmpmeta> drone-dji:GimbalYawDegree="NaN" drone-dji:GimbalPitchDegree="inf"
            drone-dji:GimbalRollDegree="720" drone-dji:FlightYawDegree="++1"
            drone-dji:FlightRollDegree="12abc" drone-dji:RelativeAltitudeX="5"
            xdrone-dji:AbsoluteAltitude="5" </x:xmpmeta>"#;
        assert_eq!(parse_dji_xmp(xmp), None);
        assert_eq!(parse_dji_xmp(b""), None);
        assert_eq!(parse_dji_xmp(b"<drone-dji:FlightPitchDegree>"), None);
    }

    #[test]
    fn dji_dewarp_data_and_flag() {
        // As a Phantom 4 RTK writes them (attribute form, leading space, date prefix).
        let xmp = br#"<x:xmpmeta> drone-dji:DewarpFlag="0"
            drone-dji:DewarpData=" 2018-03-13;3659.780000000000,3653.170000000000,-7.710000000000,45.900000000000,-0.269478000000,0.115681000000,-0.000087561900,-0.000306177000,-0.035762800000"
            </x:xmpmeta>"#;
        let d = parse_dji_xmp(xmp).unwrap();
        let v = d.dewarp_data.unwrap();
        assert_eq!(v[0], 3659.78);
        assert_eq!(v[3], 45.9);
        assert_eq!(v[8], -0.0357628);
        assert_eq!(d.dewarp_flag, Some(0.0));
        // Element form without a date; the K6 variant is a different property.
        let e = b"<drone-dji:DewarpDataK6>1,2,3</drone-dji:DewarpDataK6><drone-dji:DewarpData>3000,3000,0,0,-0.1,0,0,0,0</drone-dji:DewarpData>";
        assert_eq!(parse_dji_xmp(e).unwrap().dewarp_data.unwrap()[4], -0.1);
        // Eight numbers, a zero focal length, garbage or a flag of 2 are absent.
        for bad in [
            &br#"drone-dji:DewarpData="2020;1,1,0,0,0,0,0,0""#[..],
            br#"drone-dji:DewarpData="0,1,0,0,0,0,0,0,0""#,
            br#"drone-dji:DewarpData="3000,3000,0,0,x,0,0,0,0""#,
            br#"drone-dji:DewarpFlag="2""#,
        ] {
            let mut xmp = b"<x:xmpmeta> ".to_vec();
            xmp.extend_from_slice(bad);
            assert_eq!(parse_dji_xmp(&xmp), None, "{}", String::from_utf8_lossy(bad));
        }
    }

    #[test]
    fn dji_xmp_later_valid_value_wins_over_earlier_garbage() {
        let xmp = b"<drone-dji:GimbalYawDegree>oops</drone-dji:GimbalYawDegree> drone-dji:GimbalYawDegree=\"45\"";
        assert_eq!(parse_dji_xmp(xmp).unwrap().gimbal_yaw_deg, Some(45.0));
    }

    #[test]
    fn dji_xmp_is_linear_on_hostile_repetition() {
        let mut xmp = b"<x:xmpmeta>".to_vec();
        for _ in 0..30_000 {
            xmp.extend_from_slice(b" drone-dji:GimbalYawDegree=\"");
        }
        assert_eq!(parse_dji_xmp(&xmp), None);
    }
}

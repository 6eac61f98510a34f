//! The per-photo CSV of `skyloc locate --csv`: one row per photo, errors
//! included, in order of capture time. A CSV export of the browser page
//! is to keep to the same columns ([`COLUMNS`]) and formats.
//!
//! RFC 4180: a header line first, `\n` line ends, a field holding a comma,
//! a double quote, CR or LF quoted with its quotes doubled; an absent value
//! is an empty field. Latitudes and longitudes have 8 decimals (about 1 mm),
//! metres 3, the heading 2.

use std::borrow::Cow;
use std::path::Path;

use skyloc::pipeline::localize::LocateReport;

/// The columns, in order.
pub const COLUMNS: [&str; 14] = [
    "photo",
    "captured",
    "status",
    "latitude_deg",
    "longitude_deg",
    "height_m",
    "heading_deg",
    "sigma_east_m",
    "sigma_north_m",
    "inliers",
    "gnss_latitude_deg",
    "gnss_longitude_deg",
    "error_to_gnss_m",
    "reason",
];

/// One photo's row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PhotoRow {
    /// The photo's file name (not its folder).
    pub photo: String,
    /// Capture time, `YYYY-MM-DDTHH:MM:SS` on the camera's clock
    /// ([`LocateReport::captured`]).
    pub captured: Option<String>,
    /// `localized`, `not_localized` or `error`.
    pub status: &'static str,
    /// Camera centre latitude, WGS84 degrees.
    pub latitude_deg: Option<f64>,
    /// Camera centre longitude, WGS84 degrees.
    pub longitude_deg: Option<f64>,
    /// Camera height above the ground, metres.
    pub height_m: Option<f64>,
    /// Degrees clockwise from north.
    pub heading_deg: Option<f64>,
    /// Standard deviation of the position east, metres.
    pub sigma_east_m: Option<f64>,
    /// Standard deviation of the position north, metres.
    pub sigma_north_m: Option<f64>,
    /// PnP inliers (none for an error).
    pub inliers: Option<usize>,
    /// The photo's own GNSS latitude, WGS84 degrees.
    pub gnss_latitude_deg: Option<f64>,
    /// The photo's own GNSS longitude, WGS84 degrees.
    pub gnss_longitude_deg: Option<f64>,
    /// Horizontal distance from the fix to the photo's GNSS, metres.
    pub error_to_gnss_m: Option<f64>,
    /// Why the photo was not localized, or its error.
    pub reason: Option<String>,
}

impl PhotoRow {
    /// The row of photo `path` located as `r`.
    pub fn located(path: &Path, r: &LocateReport) -> PhotoRow {
        let sigma = |i: usize| r.covariance_m2.map(|c| c[i][i].sqrt());
        PhotoRow {
            photo: file_name(path),
            captured: r.captured.clone(),
            status: r.status.name(),
            latitude_deg: r.lat,
            longitude_deg: r.lon,
            height_m: r.height_m,
            heading_deg: r.heading_deg,
            sigma_east_m: sigma(0),
            sigma_north_m: sigma(1),
            inliers: Some(r.inliers),
            gnss_latitude_deg: r.photo_gps.map(|g| g.lat),
            gnss_longitude_deg: r.photo_gps.map(|g| g.lon),
            error_to_gnss_m: r.gps_error_m,
            reason: r.reason.clone(),
        }
    }

    /// The row of photo `path` that failed with `error` (`captured`: its
    /// capture time, when its metadata could still be read).
    pub fn failed(path: &Path, captured: Option<String>, error: &skyloc::Error) -> PhotoRow {
        PhotoRow {
            photo: file_name(path),
            captured,
            status: "error",
            reason: Some(error.to_string()),
            ..PhotoRow::default()
        }
    }
}

/// The file name of `path` (the whole of it when it has none, as `-`).
fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into())
}

/// Sorts `rows` by capture time, those without one after, each group by
/// photo name (rows alike in both keep their order).
pub fn sort_by_capture_time(rows: &mut [PhotoRow]) {
    rows.sort_by(|a, b| {
        (a.captured.is_none(), &a.captured, &a.photo).cmp(&(
            b.captured.is_none(),
            &b.captured,
            &b.photo,
        ))
    });
}

/// The CSV text of `rows`, in their order: the header, then a line per row.
pub fn to_csv(rows: &[PhotoRow]) -> String {
    let mut s = COLUMNS.join(",");
    s.push('\n');
    for r in rows {
        let fields: [Cow<str>; 14] = [
            quoted(&r.photo),
            quoted(r.captured.as_deref().unwrap_or("")),
            quoted(r.status),
            number(r.latitude_deg, 8),
            number(r.longitude_deg, 8),
            number(r.height_m, 3),
            number(r.heading_deg, 2),
            number(r.sigma_east_m, 3),
            number(r.sigma_north_m, 3),
            r.inliers.map_or(Cow::Borrowed(""), |n| n.to_string().into()),
            number(r.gnss_latitude_deg, 8),
            number(r.gnss_longitude_deg, 8),
            number(r.error_to_gnss_m, 3),
            quoted(r.reason.as_deref().unwrap_or("")),
        ];
        s += &fields.join(",");
        s.push('\n');
    }
    s
}

/// `v` with `decimals` decimals; empty when absent or not finite.
fn number(v: Option<f64>, decimals: usize) -> Cow<'static, str> {
    match v {
        Some(v) if v.is_finite() => format!("{v:.decimals$}").into(),
        _ => Cow::Borrowed(""),
    }
}

/// `field` as RFC 4180 writes it: in double quotes, its own doubled, when it
/// holds a comma, a double quote, CR or LF; else as it is.
fn quoted(field: &str) -> Cow<'_, str> {
    if field.contains([',', '"', '\r', '\n']) {
        format!("\"{}\"", field.replace('"', "\"\"")).into()
    } else {
        Cow::Borrowed(field)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(photo: &str, captured: Option<&str>) -> PhotoRow {
        PhotoRow {
            photo: photo.into(),
            captured: captured.map(Into::into),
            status: "not_localized",
            inliers: Some(3),
            ..PhotoRow::default()
        }
    }

    #[test]
    fn fields_with_separators_or_quotes_are_quoted_and_others_not() {
        assert_eq!(quoted("DJI_0018.JPG"), "DJI_0018.JPG");
        assert_eq!(quoted(""), "");
        assert_eq!(quoted("a,b"), "\"a,b\"");
        assert_eq!(quoted("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(quoted("two\nlines"), "\"two\nlines\"");
        assert_eq!(quoted("cr\rhere"), "\"cr\rhere\"");
        assert_eq!(quoted("\""), "\"\"\"\"");
    }

    #[test]
    fn the_header_comes_first_and_absent_values_are_empty_fields() {
        let mut r = row("x.jpg", None);
        r.status = "error";
        r.inliers = None;
        r.reason = Some("x.jpg: photo: not a JPEG or PNG, \"junk\"".into());
        let csv = to_csv(&[r]);
        let lines: Vec<&str> = csv.split('\n').collect();
        assert_eq!(
            lines[0],
            "photo,captured,status,latitude_deg,longitude_deg,height_m,heading_deg,\
             sigma_east_m,sigma_north_m,inliers,gnss_latitude_deg,gnss_longitude_deg,\
             error_to_gnss_m,reason"
        );
        assert_eq!(
            lines[1],
            "x.jpg,,error,,,,,,,,,,,\"x.jpg: photo: not a JPEG or PNG, \"\"junk\"\"\""
        );
        assert_eq!(lines[2], "", "every line ends in \\n");
        assert_eq!(lines.len(), 3);
        assert!(!csv.contains('\r'));
        assert_eq!(to_csv(&[]), format!("{}\n", COLUMNS.join(",")));
    }

    #[test]
    fn numbers_have_their_column_s_decimals_and_non_finite_ones_are_empty() {
        let r = PhotoRow {
            photo: "p.jpg".into(),
            captured: Some("2016-06-23T16:31:59".into()),
            status: "localized",
            latitude_deg: Some(46.842_607_081_234),
            longitude_deg: Some(-91.994_559_89),
            height_m: Some(39.8),
            heading_deg: Some(45.0),
            sigma_east_m: Some(0.123_456),
            sigma_north_m: Some(f64::NAN),
            inliers: Some(87),
            gnss_latitude_deg: Some(46.8426),
            gnss_longitude_deg: None,
            error_to_gnss_m: Some(1.5),
            reason: None,
        };
        assert_eq!(
            to_csv(&[r]).lines().nth(1).unwrap(),
            "p.jpg,2016-06-23T16:31:59,localized,46.84260708,-91.99455989,39.800,45.00,\
             0.123,,87,46.84260000,,1.500,"
        );
    }

    #[test]
    fn rows_are_ordered_by_capture_time_then_those_without_by_name() {
        let mut rows = vec![
            row("c.jpg", None),
            row("b.jpg", Some("2016-06-23T16:33:49")),
            row("a.jpg", None),
            row("z.jpg", Some("2016-06-23T16:32:06")),
            row("y.jpg", Some("2015-12-31T23:59:59")),
            row("d.jpg", Some("2016-06-23T16:32:06")),
        ];
        sort_by_capture_time(&mut rows);
        let names: Vec<&str> = rows.iter().map(|r| r.photo.as_str()).collect();
        assert_eq!(names, ["y.jpg", "d.jpg", "z.jpg", "b.jpg", "a.jpg", "c.jpg"]);
    }

    #[test]
    fn a_row_names_the_photo_by_its_file_name() {
        let e = skyloc::Error::bad_input("/some/dir/x,y.jpg", "not a JPEG or PNG");
        let r = PhotoRow::failed(Path::new("/some/dir/x,y.jpg"), None, &e);
        assert_eq!((r.photo.as_str(), r.status), ("x,y.jpg", "error"));
        assert!(r.reason.as_deref().unwrap().contains("not a JPEG or PNG"));
        assert!(to_csv(&[r]).lines().nth(1).unwrap().starts_with("\"x,y.jpg\",,error,"));
        assert_eq!(PhotoRow::failed(Path::new("-"), None, &e).photo, "-");
    }
}

//! Sidecar JSON georeferences: skyloc's schema and Brighton's
//! `orthophoto_georef.json`.

use super::crs::Crs;
use super::tile::GeoTransform;
use crate::error::{json_reason, Error, Result, ResultExt};

/// A parsed sidecar JSON: the transform and, if the file states it, the image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sidecar {
    /// Pixel ↔ CRS mapping.
    pub transform: GeoTransform,
    /// `(width, height)` in pixels, if given.
    pub size: Option<(u32, u32)>,
}

/// The transform of a sidecar JSON ([`parse_sidecar`]).
pub fn parse_sidecar_json(text: &str) -> Result<GeoTransform> {
    parse_sidecar(text).map(|s| s.transform)
}

/// Parses a sidecar JSON in skyloc's schema (below) or Brighton's
/// `orthophoto_georef.json` schema (`crs`, `pixel_size_x_m`, `pixel_size_y_m`,
/// `top_left_corner_of_top_left_pixel_easting/northing`, `width_px`, `height_px`;
/// a metric CRS is required there). `BadInput` names the missing or bad key.
///
/// # skyloc schema
///
/// Next to `tile.png`, a `tile.json` (or `tile_georef.json`, `tile.png.json`):
///
/// ```json
/// {"crs": "EPSG:32615", "origin_x": 576667.262871, "origin_y": 5188223.1477,
///  "pixel_width": 0.500329, "pixel_height": 0.500136, "width": 212, "height": 212}
/// ```
///
/// `crs` is `EPSG:326xx`/`EPSG:327xx` (UTM), `EPSG:4326` (x = lon, y = lat, degrees),
/// `EPSG:3857` (Web Mercator metres) or `LOCAL` (a local metric frame, no geographic
/// anchor); `origin_*` is the top-left corner of the top-left pixel in CRS units;
/// both pixel sizes are positive (north up); `width`/`height` are optional and,
/// when present, must equal the image's size.
pub fn parse_sidecar(text: &str) -> Result<Sidecar> {
    let what = "sidecar JSON";
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| Error::bad_input(what, json_reason(&e)))?;
    let obj = v.as_object().ok_or_else(|| Error::bad_input(what, "not a JSON object"))?;
    let num = |k: &str| -> Result<f64> {
        obj.get(k)
            .ok_or_else(|| Error::bad_input(what, format!("missing key {k:?}")))?
            .as_f64()
            .ok_or_else(|| Error::bad_input(what, format!("key {k:?} is not a number")))
    };
    let opt_size = |kw: &str, kh: &str| -> Result<Option<(u32, u32)>> {
        let get = |k: &str| -> Result<Option<u32>> {
            match obj.get(k) {
                None | Some(serde_json::Value::Null) => Ok(None),
                Some(x) => x
                    .as_u64()
                    .and_then(|n| u32::try_from(n).ok())
                    .filter(|&n| n > 0)
                    .map(Some)
                    .ok_or_else(|| {
                        Error::bad_input(what, format!("key {k:?} is not a positive integer"))
                    }),
            }
        };
        match (get(kw)?, get(kh)?) {
            (Some(w), Some(h)) => Ok(Some((w, h))),
            (None, None) => Ok(None),
            _ => Err(Error::bad_input(what, format!("{kw:?} and {kh:?} must be given together"))),
        }
    };
    let crs_text = obj
        .get("crs")
        .ok_or_else(|| Error::bad_input(what, "missing key \"crs\""))?
        .as_str()
        .ok_or_else(|| Error::bad_input(what, "key \"crs\" is not a string"))?;
    let crs = Crs::parse(crs_text).context(what)?;
    if obj.contains_key("origin_x") {
        let t = GeoTransform::new(
            crs,
            num("origin_x")?,
            num("origin_y")?,
            num("pixel_width")?,
            num("pixel_height")?,
        )
        .context(what)?;
        Ok(Sidecar { transform: t, size: opt_size("width", "height")? })
    } else if obj.contains_key("top_left_corner_of_top_left_pixel_easting") {
        if !crs.is_metric() {
            return Err(Error::bad_input(what, format!("{crs} with easting/northing keys")));
        }
        let t = GeoTransform::new(
            crs,
            num("top_left_corner_of_top_left_pixel_easting")?,
            num("top_left_corner_of_top_left_pixel_northing")?,
            num("pixel_size_x_m")?,
            num("pixel_size_y_m")?,
        )
        .context(what)?;
        Ok(Sidecar { transform: t, size: opt_size("width_px", "height_px")? })
    } else {
        Err(Error::bad_input(
            what,
            "neither skyloc's schema (origin_x, origin_y, pixel_width, pixel_height) nor \
             top_left_corner_of_top_left_pixel_easting/northing + pixel_size_x_m/y_m",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;
    use crate::geo::georef::tile::fixtures::brighton;

    #[test]
    fn sidecars() {
        let s = parse_sidecar(
            r#"{"crs":"EPSG:32615","origin_x":576667.262871,"origin_y":5188223.1477,
                "pixel_width":0.5003290000000423,"pixel_height":0.5001358962266372,"width":212,"height":212}"#,
        )
        .unwrap();
        assert_eq!(s.transform, brighton());
        assert_eq!(s.size, Some((212, 212)));
        let b = parse_sidecar(
            r#"{"crs":"EPSG:32615 (WGS 84 / UTM zone 15N)","width_px":212,"height_px":212,
                "pixel_size_x_m":0.5003290000000423,"pixel_size_y_m":0.5001358962266372,
                "top_left_corner_of_top_left_pixel_easting":576667.262871,
                "top_left_corner_of_top_left_pixel_northing":5188223.1477}"#,
        )
        .unwrap();
        assert_eq!(b, s);
        let bad = [
            "",
            "[]",
            "{}",
            r#"{"crs":5}"#,
            r#"{"crs":"EPSG:32615"}"#,
            r#"{"crs":"EPSG:32615","origin_x":1,"origin_y":2,"pixel_width":"a","pixel_height":1}"#,
            r#"{"crs":"EPSG:32615","origin_x":1,"origin_y":2,"pixel_width":-1,"pixel_height":1}"#,
            r#"{"crs":"EPSG:32615","origin_x":1,"origin_y":2,"pixel_width":1,"pixel_height":1,"width":3}"#,
            r#"{"crs":"EPSG:32615","origin_x":1,"origin_y":2,"pixel_width":1,"pixel_height":1,"width":0,"height":2}"#,
            r#"{"crs":"EPSG:4326","top_left_corner_of_top_left_pixel_easting":1}"#,
            r#"{"crs":"EPSG:4326","origin_x":1,"origin_y":200,"pixel_width":1,"pixel_height":1}"#,
        ];
        for b in bad {
            let e = parse_sidecar(b).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::BadInput, "{b}: {e}");
        }
        assert_eq!(
            parse_sidecar(r#"{"crs":"EPSG:2056","origin_x":1}"#).unwrap_err().kind(),
            ErrorKind::Unsupported
        );
    }
}

//! World files (`.pgw`, `.jgw`, `.tfw`, `.wld`) and the `.prj` files that
//! give their CRS.

use super::crs::Crs;
use super::tile::{GeoTransform, NORTH_UP_ROTATION_TOLERANCE};
use crate::error::{excerpt, Error, Result, ResultExt};

/// Parses a world file (`.pgw`, `.jgw`, `.tfw`, `.wld`): six numbers, one per
/// line — A (x size), D, B (rotations), E (−y size), C, F (the CRS position of
/// the *centre* of the top-left pixel); the origin becomes (C − A/2, F − E/2).
/// Non-zero rotations and E ≥ 0 are `Unsupported`; anything malformed `BadInput`.
pub fn parse_world_file(text: &str, crs: Crs) -> Result<GeoTransform> {
    let what = "world file";
    let vals: Vec<&str> = text.split_whitespace().collect();
    if vals.len() != 6 {
        return Err(Error::bad_input(what, format!("{} values, need exactly 6", vals.len())));
    }
    let mut v = [0.0f64; 6];
    for (i, (slot, s)) in v.iter_mut().zip(&vals).enumerate() {
        *slot = s.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
            Error::bad_input(what, format!("line {}: {} is not a finite number", i + 1, excerpt(s)))
        })?;
    }
    let [a, d, b, e, c, f] = v;
    if a == 0.0 || e == 0.0 {
        return Err(Error::bad_input(
            what,
            format!("pixel size ({a}, {e}): a pixel of no width or height is not a raster"),
        ));
    }
    let tol = NORTH_UP_ROTATION_TOLERANCE * libm::fmax(libm::fabs(a), libm::fabs(e));
    if libm::fabs(b) > tol || libm::fabs(d) > tol {
        return Err(Error::unsupported(what, "non-zero rotation terms (north-up rasters only)"));
    }
    if !(a > 0.0 && e < 0.0) {
        return Err(Error::unsupported(
            what,
            format!("pixel size ({a}, {e}) is not north-up (need A > 0, E < 0)"),
        ));
    }
    GeoTransform::new(crs, c - 0.5 * a, f - 0.5 * e, a, -e).context(what)
}

/// The CRS of a `.prj` file: `EPSG:<code>` text, or ESRI/OGC WKT whose outermost
/// `AUTHORITY["EPSG","<code>"]` (WKT1) or `ID["EPSG",<code>]` (WKT2) names a
/// supported CRS. Anything else `Unsupported`.
pub fn parse_prj(text: &str) -> Result<Crs> {
    let t = text.trim();
    if let Ok(c) = Crs::parse(t) {
        return Ok(c);
    }
    let upper = t.to_ascii_uppercase();
    for key in ["AUTHORITY[\"EPSG\",\"", "ID[\"EPSG\","] {
        if let Some(i) = upper.rfind(key) {
            let digits: String =
                upper[i + key.len()..].chars().take_while(char::is_ascii_digit).collect();
            if let Ok(code) = digits.parse::<u32>() {
                return Crs::from_epsg(code).context(".prj");
            }
        }
    }
    Err(Error::unsupported(".prj", "no EPSG code found (write EPSG:<code> into the .prj)"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;
    use crate::geo::georef::tile::fixtures::utm15;
    use crate::geo::projection::UtmZone;

    #[test]
    fn world_file() {
        let t = parse_world_file("0.5\n0\n0\n-0.25\n1000.25\n2000.125\n", utm15()).unwrap();
        assert_eq!(
            (t.origin_x, t.origin_y, t.pixel_width, t.pixel_height),
            (1000.0, 2000.25, 0.5, 0.25)
        );
        assert_eq!(t.pixel_to_crs([0.0, 0.0]), [1000.25, 2000.125]);
        let e = |s: &str| parse_world_file(s, utm15()).unwrap_err().kind();
        assert_eq!(e("0.5 0.1 0 -0.5 0 0"), ErrorKind::Unsupported);
        assert_eq!(e("0.5 0 0 0.5 0 0"), ErrorKind::Unsupported);
        assert_eq!(e("0.5 0 0 -0.5 0"), ErrorKind::BadInput);
        assert_eq!(e("0.5 0 0 -0.5 0 0 7"), ErrorKind::BadInput);
        assert_eq!(e("0.5 0 0 -0.5 nan 0"), ErrorKind::BadInput);
        assert_eq!(e("0.5 0 0 -0.5 x 0"), ErrorKind::BadInput);
        assert_eq!(e(""), ErrorKind::BadInput);
    }

    #[test]
    fn prj() {
        assert_eq!(parse_prj("EPSG:32615").unwrap(), utm15());
        let wkt = r#"PROJCS["WGS 84 / UTM zone 15N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],AUTHORITY["EPSG","4326"]],PROJECTION["Transverse_Mercator"],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AUTHORITY["EPSG","32615"]]"#;
        assert_eq!(parse_prj(wkt).unwrap(), utm15());
        assert_eq!(
            parse_prj("PROJCRS[\"x\",ID[\"EPSG\",32733]]").unwrap(),
            Crs::Utm(UtmZone { number: 33, north: false })
        );
        assert_eq!(parse_prj("PROJCS[\"no code\"]").unwrap_err().kind(), ErrorKind::Unsupported);
    }
}

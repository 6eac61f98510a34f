//! Corner indexes of tile folders: wildnav `map.csv` / `map_available.csv` and
//! aero-vloc `map_metadata.txt`, each row a tile's outer corner lat/lon.

use super::crs::Crs;
use super::tile::{GeoTransform, TileGeoref};
use crate::error::{excerpt, Error, Result, ResultExt};
use crate::geo::projection::LatLon;

/// Which file names in a folder are read as a tile index by
/// [`load_region_folder`](super::load_region_folder), in order of preference (the first present wins).
pub const INDEX_FILE_NAMES: [&str; 3] = ["map_available.csv", "map.csv", "map_metadata.txt"];

/// A tile from the lat/lon of its top-left and bottom-right *outer* corners
/// (wildnav / aero-vloc): EPSG:4326 with pixel sizes (br − tl)/size, i.e. their
/// linear interpolation `lat = tl_lat + row/h·(br_lat − tl_lat)` with their row
/// = our y + 0.5. `BadInput` unless tl is strictly north-west of br; tiles
/// crossing the antimeridian are `Unsupported`.
pub fn tile_from_corners(
    name: &str,
    width: u32,
    height: u32,
    top_left: LatLon,
    bottom_right: LatLon,
) -> Result<TileGeoref> {
    let ctx = || format!("tile {name}");
    top_left.validate().with_context(ctx)?;
    bottom_right.validate().with_context(ctx)?;
    if width == 0 || height == 0 {
        return Err(Error::bad_input(ctx(), format!("size {width}×{height} px is empty")));
    }
    if top_left.lat_deg <= bottom_right.lat_deg {
        return Err(Error::bad_input(
            ctx(),
            format!(
                "top-left latitude {} is not north of bottom-right latitude {}",
                top_left.lat_deg, bottom_right.lat_deg
            ),
        ));
    }
    if top_left.lon_deg >= bottom_right.lon_deg {
        return Err(Error::unsupported(
            ctx(),
            format!(
                "top-left longitude {} is not west of bottom-right longitude {} (south-up, mirrored and \
                 antimeridian-crossing tiles are not supported)",
                top_left.lon_deg, bottom_right.lon_deg
            ),
        ));
    }
    let t = GeoTransform::new(
        Crs::Wgs84,
        top_left.lon_deg,
        top_left.lat_deg,
        (bottom_right.lon_deg - top_left.lon_deg) / f64::from(width),
        (top_left.lat_deg - bottom_right.lat_deg) / f64::from(height),
    )
    .with_context(ctx)?;
    TileGeoref::new(name, width, height, t)
}

/// Tiles of a tile index plus the names whose images are absent.
#[derive(Clone, Debug, PartialEq)]
pub struct TileIndex {
    /// Tiles whose size is known, in file order.
    pub tiles: Vec<TileGeoref>,
    /// Names listed in the index whose size `size_of` did not know (missing files).
    pub missing: Vec<String>,
}

/// The tiles of a wildnav `map.csv` / `map_available.csv` ([`parse_map_csv_index`]),
/// dropping rows whose image size is unknown.
pub fn parse_map_csv(
    text: &str,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Result<Vec<TileGeoref>> {
    parse_map_csv_index(text, size_of).map(|i| i.tiles)
}

/// Parses a comma-separated corner index: a header naming the columns
/// `filename, top_left_lat, top_left_lon, bottom_right_lat, bottom_right_lon`
/// (case, spaces, underscores and `long`/`lng` spellings are free; quoted
/// fields allowed) and optionally `width_px, height_px` (or `width, height`).
/// Sizes come from those columns when present, else from `size_of(name)`;
/// rows `size_of` does not know go to [`TileIndex::missing`]. Each tile is built
/// by [`tile_from_corners`]. `BadInput` names the row and column.
pub fn parse_map_csv_index(
    text: &str,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Result<TileIndex> {
    parse_corner_index(text, "map.csv", split_csv_line, size_of)
}

/// Parses aero-vloc's `map_metadata.txt`: whitespace-separated
/// `filename top_left_lat top_left_lon bottom_right_lat bottom_right_lon`
/// with a header line, otherwise as [`parse_map_csv_index`].
pub fn parse_map_metadata_txt(
    text: &str,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Result<TileIndex> {
    parse_corner_index(
        text,
        "map_metadata.txt",
        |l| Ok(l.split_whitespace().map(str::to_owned).collect()),
        size_of,
    )
}

fn split_csv_line(line: &str) -> Result<Vec<String>> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut in_quotes = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, in_quotes) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => in_quotes = !in_quotes,
            (',', false) => out.push(core::mem::take(&mut cur).trim().to_owned()),
            _ => cur.push(c),
        }
    }
    if in_quotes {
        return Err(Error::bad_input("CSV", "unterminated quoted field"));
    }
    out.push(cur.trim().to_owned());
    Ok(out)
}

#[derive(Clone, Copy, PartialEq)]
enum Col {
    Name,
    TlLat,
    TlLon,
    BrLat,
    BrLon,
    Width,
    Height,
}

fn column_of(header: &str) -> Option<Col> {
    let h: String = header
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .map(|c| c.to_ascii_lowercase())
        .collect();
    let h = h.strip_suffix("deg").unwrap_or(&h);
    Some(match h {
        "filename" | "file" | "name" | "image" | "tile" => Col::Name,
        "topleftlat" | "tllat" => Col::TlLat,
        "topleftlon" | "topleftlong" | "topleftlng" | "tllon" => Col::TlLon,
        "bottomrightlat" | "brlat" => Col::BrLat,
        "bottomrightlon" | "bottomrightlong" | "bottomrightlng" | "brlon" => Col::BrLon,
        "widthpx" | "width" => Col::Width,
        "heightpx" | "height" => Col::Height,
        _ => return None,
    })
}

fn parse_corner_index(
    text: &str,
    file: &str,
    split: impl Fn(&str) -> Result<Vec<String>>,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Result<TileIndex> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines =
        text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty());
    let (hline, header) = lines.next().ok_or_else(|| Error::bad_input(file, "empty file"))?;
    let header = split(header).context(format!("{file} line {hline}"))?;
    let columns = IndexColumns::of(&header, file)?;
    let mut out = TileIndex { tiles: Vec::new(), missing: Vec::new() };
    for (ln, line) in lines {
        let ctx = || format!("{file} line {ln}");
        let f = split(line).with_context(ctx)?;
        if f.len() != header.len() {
            return Err(Error::bad_input(
                ctx(),
                format!("{} fields, the header has {}", f.len(), header.len()),
            ));
        }
        columns.read_row(&f, &ctx, &size_of, &mut out)?;
    }
    Ok(out)
}

/// Where a corner index's header puts each column.
struct IndexColumns {
    /// Name, top-left lat, top-left lon, bottom-right lat, bottom-right lon.
    at: [usize; 5],
    /// Width and height, when the index has them.
    size: Option<(usize, usize)>,
}

impl IndexColumns {
    fn of(header: &[String], file: &str) -> Result<IndexColumns> {
        let cols: Vec<Option<Col>> = header.iter().map(|h| column_of(h)).collect();
        let idx = |c: Col| cols.iter().position(|&x| x == Some(c));
        let need = [
            (Col::Name, "filename"),
            (Col::TlLat, "top_left_lat"),
            (Col::TlLon, "top_left_lon"),
            (Col::BrLat, "bottom_right_lat"),
            (Col::BrLon, "bottom_right_lon"),
        ];
        let mut at = [0usize; 5];
        for (slot, (c, name)) in at.iter_mut().zip(need) {
            *slot = idx(c).ok_or_else(|| {
                Error::bad_input(
                    format!("{file} header"),
                    format!("no {name} column in {}", excerpt(&header.join(","))),
                )
            })?;
        }
        let size = match (idx(Col::Width), idx(Col::Height)) {
            (Some(w), Some(h)) => Some((w, h)),
            (None, None) => None,
            _ => {
                return Err(Error::bad_input(
                    format!("{file} header"),
                    "width and height columns must come together",
                ))
            }
        };
        Ok(IndexColumns { at, size })
    }

    /// Adds row `f` to `out`: a tile, or a missing name when its size is unknown.
    fn read_row(
        &self,
        f: &[String],
        ctx: &dyn Fn() -> String,
        size_of: &impl Fn(&str) -> Option<(u32, u32)>,
        out: &mut TileIndex,
    ) -> Result<()> {
        let at = self.at;
        let name = f[at[0]].as_str();
        if name.is_empty() {
            return Err(Error::bad_input(ctx(), "empty file name"));
        }
        if out.tiles.iter().any(|t| t.name == name) || out.missing.iter().any(|m| m == name) {
            return Err(Error::bad_input(ctx(), format!("tile {} is listed twice", excerpt(name))));
        }
        let num = |i: usize, col: &str| -> Result<f64> {
            f[i].parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                Error::bad_input(ctx(), format!("{col} {} is not a finite number", excerpt(&f[i])))
            })
        };
        let tl = LatLon::new(num(at[1], "top_left_lat")?, num(at[2], "top_left_lon")?)
            .with_context(ctx)?;
        let br = LatLon::new(num(at[3], "bottom_right_lat")?, num(at[4], "bottom_right_lon")?)
            .with_context(ctx)?;
        let size = match self.size {
            Some((wi, hi)) => {
                Some((size_field(f, wi, "width", ctx)?, size_field(f, hi, "height", ctx)?))
            }
            None => size_of(name),
        };
        match size {
            Some((w, h)) => {
                out.tiles.push(tile_from_corners(name, w, h, tl, br).with_context(ctx)?)
            }
            None => out.missing.push(name.to_owned()),
        }
        Ok(())
    }
}

/// Field `i` of a row as a positive pixel count.
fn size_field(f: &[String], i: usize, col: &str, ctx: &dyn Fn() -> String) -> Result<u32> {
    f[i].parse::<u32>().ok().filter(|&v| v > 0).ok_or_else(|| {
        Error::bad_input(ctx(), format!("{col} {} is not a positive integer", excerpt(&f[i])))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    const MAP_CSV: &str =
        "Filename, Top_left_lat,Top_left_lon,Bottom_right_lat,Bottom_right_long\n\
        \"sat_map_00.png\",   60.403962,    22.460441,   60.402409,    22.464059\n\
        \"sat_map_07.png\",  60.405514,  22.464053,  60.403961,  22.467671";

    #[test]
    fn map_csv_variants() {
        let idx = parse_map_csv_index(MAP_CSV, |n| (n == "sat_map_00.png").then_some((1469, 1274)))
            .unwrap();
        assert_eq!(idx.missing, vec!["sat_map_07.png".to_owned()]);
        let t = &idx.tiles[0];
        assert_eq!((t.name.as_str(), t.width, t.height), ("sat_map_00.png", 1469, 1274));
        assert_eq!((t.transform.origin_x, t.transform.origin_y), (22.460441, 60.403962));
        // wildnav's own linear interpolation with (col, row) = ours + 0.5
        let p = t.transform.pixel_to_latlon([686.6, 590.4]).unwrap();
        let lat = 60.403962 + 590.9 / 1274.0 * (60.402409 - 60.403962);
        let lon = 22.460441 + 687.1 / 1469.0 * (22.464059 - 22.460441);
        assert!((p.lat_deg - lat).abs() < 1e-12 && (p.lon_deg - lon).abs() < 1e-12);
        let clean = "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon,width_px,height_px\r\n\
            sat_map_00.png,60.403962,22.460441,60.402409,22.464059,1469,1274\r\n";
        let tiles = parse_map_csv(clean, |_| None).unwrap();
        assert_eq!(tiles, vec![t.clone()]);
        // A spreadsheet's UTF-8 byte-order mark before the header.
        let tiles = parse_map_csv(&format!("\u{feff}{clean}"), |_| None).unwrap();
        assert_eq!(tiles, vec![t.clone()]);
    }

    #[test]
    fn index_errors_quote_at_most_the_start_of_a_long_field() {
        let header = "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon";
        let long = "9".repeat(100_000) + "x";
        let e = parse_map_csv(&format!("{header}\na.png,{long},1,0,2\n"), |_| Some((10, 10)));
        let e = e.unwrap_err().to_string();
        assert!(e.contains("top_left_lat") && e.contains("100001 characters"), "{e}");
        assert!(e.len() < 300, "{} characters", e.len());
        let e = parse_map_csv(&format!("{}\n", "h".repeat(100_000)), |_| None).unwrap_err();
        assert!(e.to_string().len() < 300, "{e}");
    }

    #[test]
    fn map_csv_errors() {
        let e = |s: &str| parse_map_csv(s, |_| Some((10, 10))).unwrap_err();
        let h = "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon\n";
        assert_eq!(e("").kind(), ErrorKind::BadInput);
        assert!(e("filename,a,b\nx,1,2").to_string().contains("top_left_lat"));
        let cases = [
            format!("{h}a.png,60.4,22.4,60.3"),
            format!("{h}a.png,north,22.4,60.3,22.5"),
            format!("{h}a.png,95,22.4,60.3,22.5"),
            format!("{h}a.png,60.3,22.4,60.4,22.5"),
            format!("{h}a.png,60.4,22.4,60.3,22.5\na.png,60.4,22.4,60.3,22.5"),
            format!("{h},60.4,22.4,60.3,22.5"),
            format!("{h}\"a.png,60.4,22.4,60.3,22.5"),
            format!("{h}a.png,inf,22.4,60.3,22.5"),
            "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon,width_px\na,1,1,0,2,5".to_owned(),
            "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon,width,height\na,1,1,0,2,5,-1".to_owned(),
        ];
        for c in &cases {
            let err = e(c);
            assert_eq!(err.kind(), ErrorKind::BadInput, "{c}: {err}");
        }
        assert!(e(&cases[3]).to_string().contains("line 2"), "{}", e(&cases[3]));
        assert_eq!(e(&format!("{h}a.png,60.4,22.5,60.3,22.4")).kind(), ErrorKind::Unsupported);
        // empty index: fine, no tiles
        assert!(parse_map_csv(h, |_| None).unwrap().is_empty());
    }

    #[test]
    fn map_metadata_txt() {
        let txt = "filename top_left_lat top_left_lon bottom_right_lat bottom_right_lon\n\
            0.png 55.5441183336449 38.24398659277347 55.540385063661006 38.25085304785159\n\
            1.png 55.5441183336449 38.25085304785159 55.540385063661006 38.25771950292972\n";
        let idx = parse_map_metadata_txt(txt, |_| Some((1280, 1230))).unwrap();
        assert_eq!(idx.tiles.len(), 2);
        let c0 = idx.tiles[0].corners_latlon().unwrap();
        let c1 = idx.tiles[1].corners_latlon().unwrap();
        assert!((c0[1].lon_deg - c1[0].lon_deg).abs() < 1e-12);
        assert!(parse_map_metadata_txt("filename x\n0.png 1", |_| None).is_err());
    }
}

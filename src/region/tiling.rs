//! Cutting a large georeferenced image into overlapping square reference
//! tiles whose ground size matches the expected photo footprint.

use crate::error::{Error, Result};
use crate::geo::georef::{GeoTransform, TileGeoref};

/// Default ground side of a reference tile, metres: about the footprint of a
/// nadir photo from 40–60 m with a 70–80° field of view (Brighton's photos
/// cover 68 m × 38 m).
pub const DEFAULT_TILE_SIDE_M: f64 = 100.0;

/// Default overlap of neighbouring tiles, fraction of the side: every point
/// is at least a quarter of a tile from some tile's border.
pub const DEFAULT_TILE_OVERLAP: f64 = 0.5;

/// Smallest accepted ground side of a tile, metres: a photo's footprint is
/// tens of metres; below a metre a tile is a few pixels of any orthophoto
/// and would be silently enlarged to [`MIN_TILE_SIDE_PX`].
pub const MIN_TILE_SIDE_M: f64 = 1.0;

/// Largest accepted ground side of a tile, metres: 10 km, the footprint of a
/// photo from several kilometres up, far beyond a UAV's.
pub const MAX_TILE_SIDE_M: f64 = 10_000.0;

/// Smallest tile side, pixels: below the network input side a tile is upsampled.
pub const MIN_TILE_SIDE_PX: u32 = 32;

/// A tile's pixel rectangle inside its source image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct TileRect {
    /// Left column.
    pub x0: u32,
    /// Top row.
    pub y0: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// Evenly spaced starts of windows of `size` over `len`, overlapping by at
/// least `overlap`, the first at 0 and the last ending at `len`.
fn starts(len: u32, size: u32, overlap: f64) -> Vec<u32> {
    if size >= len {
        return vec![0];
    }
    let step = (f64::from(size) * (1.0 - overlap)).max(1.0);
    let n = (f64::from(len - size) / step).ceil() as u32 + 1;
    (0..n)
        .map(|i| ((f64::from(len - size) * f64::from(i) / f64::from(n - 1)).round()) as u32)
        .collect()
}

/// Rectangles of square tiles of ground side `side_m` (clipped to the image)
/// covering an image of `size` pixels with ground sample distance `gsd_m`.
///
/// Errors ([`Error::BadInput`]) for non-positive sizes, a side outside
/// [`MIN_TILE_SIDE_M`] ..= [`MAX_TILE_SIDE_M`], or an overlap outside `[0, 0.9]`.
pub fn plan_tiles(
    size: (u32, u32),
    gsd_m: f64,
    side_m: f64,
    overlap: f64,
) -> Result<Vec<TileRect>> {
    if size.0 == 0
        || size.1 == 0
        || !(gsd_m > 0.0 && gsd_m.is_finite())
        || !(side_m > 0.0 && side_m.is_finite())
    {
        return Err(Error::bad_input(
            "tiling",
            format!("image {size:?}, GSD {gsd_m} m, side {side_m} m"),
        ));
    }
    if !(MIN_TILE_SIDE_M..=MAX_TILE_SIDE_M).contains(&side_m) {
        return Err(Error::bad_input(
            "tiling",
            format!("tile side {side_m} m is outside {MIN_TILE_SIDE_M} ..= {MAX_TILE_SIDE_M} m"),
        ));
    }
    if !(0.0..=0.9).contains(&overlap) {
        return Err(Error::bad_input("tiling", format!("overlap {overlap} is outside [0, 0.9]")));
    }
    let side = ((side_m / gsd_m).round().min(f64::from(u32::MAX)) as u32).max(MIN_TILE_SIDE_PX);
    let (w, h) = (side.min(size.0), side.min(size.1));
    let mut out = Vec::new();
    for &y0 in &starts(size.1, h, overlap) {
        for &x0 in &starts(size.0, w, overlap) {
            out.push(TileRect { x0, y0, width: w, height: h });
        }
    }
    Ok(out)
}

/// The georeference of `rect` cut from `source` (same CRS and pixel size,
/// origin moved to the rectangle's top-left corner).
pub fn crop_georef(source: &TileGeoref, rect: &TileRect, name: String) -> Result<TileGeoref> {
    let t = &source.transform;
    let transform = GeoTransform {
        crs: t.crs,
        origin_x: t.origin_x + f64::from(rect.x0) * t.pixel_width,
        origin_y: t.origin_y - f64::from(rect.y0) * t.pixel_height,
        pixel_width: t.pixel_width,
        pixel_height: t.pixel_height,
    };
    TileGeoref::new(name, rect.width, rect.height, transform)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::georef::Crs;

    #[test]
    fn tiles_cover_the_image_with_the_overlap_and_touch_both_edges() {
        let r = plan_tiles((1280, 1230), 0.338, 100.0, 0.5).unwrap();
        let side = (100.0f64 / 0.338).round() as u32;
        assert!(r.iter().all(|t| t.width == side && t.height == side));
        let xs: Vec<u32> = r.iter().filter(|t| t.y0 == 0).map(|t| t.x0).collect();
        assert_eq!(xs.first(), Some(&0));
        assert_eq!(xs.last().map(|x| x + side), Some(1280));
        assert!(xs.windows(2).all(|p| p[1] - p[0] <= side / 2));
        let small = plan_tiles((212, 212), 0.5, 100.0, 0.5).unwrap();
        assert_eq!(small.len(), 4);
        assert_eq!(
            plan_tiles((50, 40), 0.5, 100.0, 0.5).unwrap(),
            vec![TileRect { x0: 0, y0: 0, width: 50, height: 40 }]
        );
        assert!(plan_tiles((50, 40), 0.5, 100.0, 0.95).is_err());
        for side in [0.001, 0.999, 10_001.0] {
            let e = plan_tiles((50, 40), 0.5, side, 0.5).unwrap_err();
            assert!(e.to_string().contains(&format!("tile side {side} m")), "{e}");
        }
    }

    #[test]
    fn crop_georef_moves_the_origin_only() {
        let src = TileGeoref::new(
            "s",
            1000,
            800,
            GeoTransform {
                crs: Crs::LocalMetric,
                origin_x: 100.0,
                origin_y: 500.0,
                pixel_width: 0.5,
                pixel_height: 0.25,
            },
        )
        .unwrap();
        let rect = TileRect { x0: 10, y0: 20, width: 100, height: 100 };
        let t = crop_georef(&src, &rect, "c".into()).unwrap();
        let a = t.transform.pixel_to_crs([3.0, 4.0]);
        let b = src.transform.pixel_to_crs([13.0, 24.0]);
        assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
    }
}

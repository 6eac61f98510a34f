//! Reference tiles for a bundle: a georeferenced image cut into tiles
//! ([`crate::tiling`]), each described by the network ([`crate::features`])
//! and rendered as a small JPEG for the map.
//!
//! Reference imagery often has pixels without data (an orthophoto's
//! transparent outside, alpha 0). The network would describe whatever fill
//! colour they carry, and in a flat fill its descriptors differ only by their
//! position in the input, so they match the same position in a photo's view
//! and form a consistent, wrong set of correspondences (measured on padded
//! image pairs: `training/eval_pairs.py --pad-margin`). So no-data pixels are
//! painted black, as the padding of the training crops is, and no keypoint is
//! kept within [`NODATA_MARGIN_NET_PX`] network pixels of one — the rule a
//! photo view's padding already follows ([`crate::views`]).

use crate::bundle::{TileRecord, TilingInfo};
use crate::error::{Error, Result, ResultExt};
use crate::features::Extractor;
use crate::georef::TileGeoref;
use crate::keypoints::Keypoints;
use crate::tiling::{crop_georef, plan_tiles, TileRect};
use image::{DynamicImage, RgbImage};

/// Longest side of the map image stored per tile, pixels (the map shows a
/// tile a few hundred pixels wide; features come from the full-resolution crop).
pub const DISPLAY_IMAGE_SIDE_PX: u32 = 320;

/// JPEG quality of the stored map images.
pub const DISPLAY_JPEG_QUALITY: u8 = 80;

/// No keypoint of a tile lies within this many network pixels of a no-data
/// pixel (the same margin as a photo view's padding).
pub const NODATA_MARGIN_NET_PX: f64 = crate::views::VIEW_BORDER_MARGIN_NET_PX;

/// A tile with a larger share of no-data pixels is left out of the bundle:
/// its global descriptor would mostly describe the fill.
pub const MAX_TILE_NODATA_FRACTION: f64 = 0.5;

/// Which pixels of a reference image hold no data (alpha 0), with a summed
/// area table so that "any no-data pixel in this box" is O(1).
#[derive(Clone, Debug, PartialEq)]
pub struct NoDataMask {
    width: u32,
    height: u32,
    /// `(width + 1) × (height + 1)` prefix counts of no-data pixels.
    sums: Vec<u32>,
}

impl NoDataMask {
    /// The mask of `nodata(x, y)` over a `width × height` image.
    pub fn from_fn(width: u32, height: u32, nodata: impl Fn(u32, u32) -> bool) -> NoDataMask {
        let w1 = width as usize + 1;
        let mut sums = vec![0u32; w1 * (height as usize + 1)];
        for y in 0..height {
            let mut row = 0u32;
            for x in 0..width {
                row += u32::from(nodata(x, y));
                let i = (y as usize + 1) * w1 + x as usize + 1;
                sums[i] = sums[i - w1] + row;
            }
        }
        NoDataMask { width, height, sums }
    }

    /// The alpha-0 pixels of `image`; `None` when it has no alpha channel or
    /// every pixel holds data.
    pub fn from_alpha(image: &DynamicImage) -> Option<NoDataMask> {
        if !image.color().has_alpha() {
            return None;
        }
        let converted;
        let rgba = match image.as_rgba8() {
            Some(rgba) => rgba,
            None => {
                converted = image.to_rgba8();
                &converted
            }
        };
        let mask =
            NoDataMask::from_fn(rgba.width(), rgba.height(), |x, y| rgba.get_pixel(x, y)[3] == 0);
        (mask.count(0, 0, mask.width, mask.height) > 0).then_some(mask)
    }

    /// No-data pixels with `x0 ≤ x < x1`, `y0 ≤ y < y1` (clamped to the image).
    pub fn count(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> u32 {
        let (x1, y1) = (x1.min(self.width), y1.min(self.height));
        if x0 >= x1 || y0 >= y1 {
            return 0;
        }
        let w1 = self.width as usize + 1;
        let at = |x: u32, y: u32| self.sums[y as usize * w1 + x as usize];
        at(x1, y1) + at(x0, y0) - at(x0, y1) - at(x1, y0)
    }

    /// True when a no-data pixel lies within `radius` pixels (a square, as
    /// the views' margin) of the pixel centre `p` (crate convention).
    pub fn near(&self, p: [f64; 2], radius: f64) -> bool {
        let lo = |v: f64| (v - radius).round().max(0.0) as u32;
        let hi = |v: f64| ((v + radius).round() + 1.0).max(0.0) as u32;
        self.count(lo(p[0]), lo(p[1]), hi(p[0]), hi(p[1])) > 0
    }

    /// Share of no-data pixels in `rect`.
    pub fn fraction_in(&self, rect: &TileRect) -> f64 {
        let n = self.count(rect.x0, rect.y0, rect.x0 + rect.width, rect.y0 + rect.height);
        f64::from(n) / (f64::from(rect.width) * f64::from(rect.height)).max(1.0)
    }
}

/// Decodes a reference image (PNG, JPEG, TIFF, ... as the `image` crate
/// reads them) into RGB pixels and its no-data mask. `what` names it in errors.
pub fn decode_reference_image(bytes: &[u8], what: &str) -> Result<(RgbImage, Option<NoDataMask>)> {
    let dynamic = image::load_from_memory(bytes)
        .map_err(|e| Error::bad_input(what, format!("cannot decode: {e}")))?;
    let mask = NoDataMask::from_alpha(&dynamic);
    Ok((dynamic.to_rgb8(), mask))
}

/// The crop `rect` of `image` with its no-data pixels painted black.
fn crop_painted(image: &RgbImage, nodata: Option<&NoDataMask>, rect: &TileRect) -> RgbImage {
    let mut crop =
        image::imageops::crop_imm(image, rect.x0, rect.y0, rect.width, rect.height).to_image();
    if let Some(m) = nodata {
        for (x, y, px) in crop.enumerate_pixels_mut() {
            if m.count(rect.x0 + x, rect.y0 + y, rect.x0 + x + 1, rect.y0 + y + 1) > 0 {
                *px = image::Rgb([0, 0, 0]);
            }
        }
    }
    crop
}

/// `k` without the keypoints (tile pixels) within `radius` tile pixels of a
/// no-data pixel of the tile at `rect`, then at most `max` (0 = all) of the
/// rest, in their order (highest score first).
fn keep_away_from_nodata(
    k: Keypoints,
    nodata: Option<&NoDataMask>,
    rect: &TileRect,
    radius: f64,
    max: usize,
) -> Keypoints {
    let mut kept = Keypoints { dim: k.dim, ..Keypoints::default() };
    for (i, &p) in k.positions.iter().enumerate() {
        if max > 0 && kept.len() >= max {
            break;
        }
        let (Some(d), Some(&s)) = (k.descriptor(i), k.scores.get(i)) else { continue };
        let image_p = [p[0] + f64::from(rect.x0), p[1] + f64::from(rect.y0)];
        if nodata.is_some_and(|m| m.near(image_p, radius)) {
            continue;
        }
        kept.positions.push(p);
        kept.scores.push(s);
        kept.descriptors.extend_from_slice(d);
    }
    kept
}

/// The bundle records of one georeferenced `image` (`georef` describes it;
/// sizes must agree; `nodata` marks its pixels without data, see the module
/// docs), cut per `tiling`, tile names `"{region}/{stem}@{x0},{y0}"`. Tiles
/// with more than [`MAX_TILE_NODATA_FRACTION`] no-data pixels are left out.
///
/// Errors: a size mismatch (image, mask, georeference) or an unusable
/// georeference ([`Error::BadInput`]), network failures.
pub fn describe_reference_image(
    extractor: &Extractor,
    image: &RgbImage,
    nodata: Option<&NoDataMask>,
    georef: &TileGeoref,
    region: &str,
    stem: &str,
    tiling: &TilingInfo,
) -> Result<Vec<TileRecord>> {
    let sizes_agree = image.dimensions() == (georef.width, georef.height)
        && nodata.is_none_or(|m| (m.width, m.height) == image.dimensions());
    if !sizes_agree {
        return Err(Error::bad_input(
            format!("{region}/{stem}"),
            "image size differs from its georeference or no-data mask",
        ));
    }
    let gsd = georef.ground_sample_distance_m().with_context(|| format!("{region}/{stem}"))?;
    let mut out = Vec::new();
    for rect in plan_tiles(image.dimensions(), gsd, tiling.tile_side_m, tiling.overlap)? {
        if nodata.is_some_and(|m| m.fraction_in(&rect) > MAX_TILE_NODATA_FRACTION) {
            continue;
        }
        let name = format!("{region}/{stem}@{},{}", rect.x0, rect.y0);
        let crop = crop_painted(image, nodata, &rect);
        let mut f = extractor.describe_tile(&crop, 0).with_context(|| &name)?;
        let radius = NODATA_MARGIN_NET_PX * f64::from(rect.width.max(rect.height))
            / f64::from(extractor.input_size().0.max(1));
        f.keypoints =
            keep_away_from_nodata(f.keypoints, nodata, &rect, radius, tiling.max_keypoints);
        let side_m = f64::from(rect.width.max(rect.height)) * gsd;
        out.push(TileRecord {
            region: region.to_owned(),
            georef: crop_georef(georef, &rect, name.clone())?,
            network_gsd_m: side_m / f64::from(extractor.input_size().0),
            global: f.global,
            keypoints: f.keypoints.positions,
            scores: f.keypoints.scores,
            descriptors: f.keypoints.descriptors,
            image: display_jpeg(&crop)?,
            image_mime: "image/jpeg".into(),
        });
    }
    Ok(out)
}

/// The tile downscaled to at most [`DISPLAY_IMAGE_SIDE_PX`] and JPEG-encoded.
pub fn display_jpeg(tile: &RgbImage) -> Result<Vec<u8>> {
    let scale = (f64::from(DISPLAY_IMAGE_SIDE_PX)
        / f64::from(tile.width().max(tile.height()).max(1)))
    .min(1.0);
    let display = image::imageops::resize(
        tile,
        ((f64::from(tile.width()) * scale).round() as u32).max(1),
        ((f64::from(tile.height()) * scale).round() as u32).max(1),
        image::imageops::FilterType::Triangle,
    );
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, DISPLAY_JPEG_QUALITY)
        .encode_image(&display)
        .map_err(|e| Error::internal("tile JPEG", e.to_string()))?;
    Ok(jpeg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x0: u32, y0: u32, width: u32, height: u32) -> TileRect {
        TileRect { x0, y0, width, height }
    }

    #[test]
    fn box_counts_match_a_direct_count() {
        let nodata = |x: u32, y: u32| (x * 7 + y * 3).is_multiple_of(5) || x > 17;
        let m = NoDataMask::from_fn(20, 13, nodata);
        for (x0, y0, x1, y1) in
            [(0, 0, 20, 13), (3, 2, 9, 11), (5, 5, 6, 6), (18, 0, 40, 40), (7, 7, 7, 9)]
        {
            let direct = (y0..y1.min(13))
                .flat_map(|y| (x0..x1.min(20)).map(move |x| (x, y)))
                .filter(|&(x, y)| nodata(x, y))
                .count() as u32;
            assert_eq!(m.count(x0, y0, x1, y1), direct, "box {x0},{y0}..{x1},{y1}");
        }
    }

    #[test]
    fn near_uses_a_square_of_the_radius_around_the_pixel_centre() {
        let m = NoDataMask::from_fn(30, 30, |x, y| x == 20 && y == 10);
        assert!(m.near([20.0, 10.0], 0.0));
        assert!(m.near([14.0, 16.0], 6.0));
        assert!(!m.near([13.0, 10.0], 6.0));
        assert!(!m.near([20.0, 17.0], 6.0));
        assert!(!m.near([0.0, 0.0], 6.0));
    }

    #[test]
    fn only_images_with_transparent_pixels_get_a_mask() {
        let mut rgba = image::RgbaImage::from_pixel(8, 6, image::Rgba([255, 255, 255, 255]));
        assert!(NoDataMask::from_alpha(&DynamicImage::ImageRgba8(rgba.clone())).is_none());
        rgba.put_pixel(2, 3, image::Rgba([255, 255, 255, 0]));
        let m = NoDataMask::from_alpha(&DynamicImage::ImageRgba8(rgba)).expect("mask");
        assert_eq!(m.count(0, 0, 8, 6), 1);
        assert_eq!(m.count(2, 3, 3, 4), 1);
        assert!(NoDataMask::from_alpha(&DynamicImage::ImageRgb8(RgbImage::new(8, 6))).is_none());
        assert!((m.fraction_in(&rect(0, 0, 8, 6)) - 1.0 / 48.0).abs() < 1e-12);
    }

    #[test]
    fn no_data_pixels_are_painted_black_in_the_crop() {
        let img = RgbImage::from_pixel(10, 10, image::Rgb([200, 100, 50]));
        let m = NoDataMask::from_fn(10, 10, |x, _| x >= 8);
        let crop = crop_painted(&img, Some(&m), &rect(4, 2, 6, 5));
        for (x, _, px) in crop.enumerate_pixels() {
            let want = if x + 4 >= 8 { [0, 0, 0] } else { [200, 100, 50] };
            assert_eq!(px.0, want, "column {x}");
        }
        assert_eq!(crop_painted(&img, None, &rect(0, 0, 3, 3)).get_pixel(1, 1).0, [200, 100, 50]);
    }

    #[test]
    fn keypoints_near_no_data_are_dropped_before_the_cap() {
        let k = Keypoints {
            positions: vec![[1.0, 1.0], [9.0, 9.0], [2.0, 8.0], [5.0, 5.0]],
            scores: vec![4.0, 3.0, 2.0, 1.0],
            descriptors: vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0],
            dim: 2,
        };
        // No data in image columns >= 16; the tile starts at column 6, so its
        // column 9 is image column 15 — within 2 px of no data.
        let m = NoDataMask::from_fn(20, 20, |x, _| x >= 16);
        let r = rect(6, 0, 12, 12);
        let kept = keep_away_from_nodata(k.clone(), Some(&m), &r, 2.0, 2);
        assert_eq!(kept.positions, vec![[1.0, 1.0], [2.0, 8.0]]);
        assert_eq!(kept.scores, vec![4.0, 2.0]);
        assert_eq!(kept.descriptors, vec![1.0, 0.0, 1.0, 0.0]);
        let all = keep_away_from_nodata(k.clone(), None, &r, 2.0, 0);
        assert_eq!(all, k);
    }
}

//! Reference tiles for a bundle: a georeferenced image cut into tiles
//! ([`crate::tiling`]), each described by the network ([`crate::features`])
//! and rendered as a small JPEG for the map.

use crate::bundle::{TileRecord, TilingInfo};
use crate::error::{Error, Result, ResultExt};
use crate::features::Extractor;
use crate::georef::TileGeoref;
use crate::tiling::{crop_georef, plan_tiles};
use image::RgbImage;

/// Longest side of the map image stored per tile, pixels (the map shows a
/// tile a few hundred pixels wide; features come from the full-resolution crop).
pub const DISPLAY_IMAGE_SIDE_PX: u32 = 320;

/// JPEG quality of the stored map images.
pub const DISPLAY_JPEG_QUALITY: u8 = 80;

/// The bundle records of one georeferenced `image` (`georef` describes it;
/// sizes must agree), cut per `tiling`, tile names `"{region}/{stem}@{x0},{y0}"`.
///
/// Errors: a size mismatch or an unusable georeference ([`Error::BadInput`]),
/// network failures.
pub fn describe_reference_image(
    extractor: &Extractor,
    image: &RgbImage,
    georef: &TileGeoref,
    region: &str,
    stem: &str,
    tiling: &TilingInfo,
) -> Result<Vec<TileRecord>> {
    if image.dimensions() != (georef.width, georef.height) {
        return Err(Error::bad_input(
            format!("{region}/{stem}"),
            "image size differs from its georeference",
        ));
    }
    let gsd = georef.ground_sample_distance_m().with_context(|| format!("{region}/{stem}"))?;
    let mut out = Vec::new();
    for rect in plan_tiles(image.dimensions(), gsd, tiling.tile_side_m, tiling.overlap)? {
        let name = format!("{region}/{stem}@{},{}", rect.x0, rect.y0);
        let crop =
            image::imageops::crop_imm(image, rect.x0, rect.y0, rect.width, rect.height).to_image();
        let f = extractor.describe_tile(&crop, tiling.max_keypoints).with_context(|| &name)?;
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

//! Reference tiles for a bundle: a georeferenced image cut into tiles
//! ([`crate::region::tiling`]), each described by the network ([`crate::features::extractor`])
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
//! photo view's padding already follows ([`crate::features::views`]). A pixel has no
//! data when its alpha is 0, or, in a losslessly coded TIFF that declares a
//! no-data value (GDAL's `GDAL_NODATA`, [`crate::geo::georef::geotiff_nodata`]),
//! when every colour band holds that value. A TIFF holding an internal mask
//! image (GDAL's mask band) is refused: the mask is not read, and ignoring it
//! would describe its fill as ground.

use crate::error::{Error, Result, ResultExt};
use crate::features::extractor::Extractor;
use crate::features::keypoints::Keypoints;
use crate::geo::georef::TileGeoref;
use crate::region::bundle::{TileInput, TilingInfo};
use crate::region::tiling::{crop_georef, plan_tiles, TileRect};
use image::{DynamicImage, RgbImage};

/// Largest reference image file read, bytes (1 GiB): twice the `image`
/// crate's default decoder allocation cap (512 MiB), room for a GeoTIFF's
/// overviews and metadata beside its full-resolution image; a larger file
/// could not be decoded within that cap.
pub const MAX_REFERENCE_IMAGE_BYTES: u64 = 1 << 30;

/// Longest side of the map image stored per tile, pixels (the map shows a
/// tile a few hundred pixels wide; features come from the full-resolution crop).
pub const DISPLAY_IMAGE_SIDE_PX: u32 = 320;

/// JPEG quality of the stored map images.
pub const DISPLAY_JPEG_QUALITY: u8 = 80;

/// No keypoint of a tile lies within this many network pixels of a no-data
/// pixel (the same margin as a photo view's padding).
pub const NODATA_MARGIN_NET_PX: f64 = crate::features::views::VIEW_BORDER_MARGIN_NET_PX;

/// A tile with a larger share of no-data pixels is left out of the bundle:
/// its global descriptor would mostly describe the fill.
pub const MAX_TILE_NODATA_FRACTION: f64 = 0.5;

/// Which pixels of a reference image hold no data (alpha 0, or the file's
/// no-data value), with a summed area table so that "any no-data pixel in
/// this box" is O(1).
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
        NoDataMask::of_image(image, None)
    }

    /// The pixels of `image` without data: alpha 0, or (with `nodata_value`)
    /// every colour band equal to it — a NaN value matches NaN samples.
    /// `None` when every pixel holds data.
    pub fn of_image(image: &DynamicImage, nodata_value: Option<f64>) -> Option<NoDataMask> {
        if nodata_value.is_none() && !image.color().has_alpha() {
            return None;
        }
        let (w, h, v) = (image.width(), image.height(), nodata_value);
        match image {
            DynamicImage::ImageLuma8(i) => mask_of(w, h, i.as_raw(), 1, false, v),
            DynamicImage::ImageLumaA8(i) => mask_of(w, h, i.as_raw(), 2, true, v),
            DynamicImage::ImageRgb8(i) => mask_of(w, h, i.as_raw(), 3, false, v),
            DynamicImage::ImageRgba8(i) => mask_of(w, h, i.as_raw(), 4, true, v),
            DynamicImage::ImageLuma16(i) => mask_of(w, h, i.as_raw(), 1, false, v),
            DynamicImage::ImageLumaA16(i) => mask_of(w, h, i.as_raw(), 2, true, v),
            DynamicImage::ImageRgb16(i) => mask_of(w, h, i.as_raw(), 3, false, v),
            DynamicImage::ImageRgba16(i) => mask_of(w, h, i.as_raw(), 4, true, v),
            DynamicImage::ImageRgb32F(i) => mask_of(w, h, i.as_raw(), 3, false, v),
            DynamicImage::ImageRgba32F(i) => mask_of(w, h, i.as_raw(), 4, true, v),
            // A layout the crate may add later: its samples are not in the
            // file's units once converted, so only its alpha counts.
            other => {
                let rgba = other.to_rgba32f();
                mask_of(w, h, rgba.as_raw(), 4, other.color().has_alpha(), None)
            }
        }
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

/// The mask of a `w × h` image of interleaved `samples` (`channels` per
/// pixel, the last one alpha when `alpha`): a pixel has no data when its
/// alpha is zero or every colour sample equals `value`. `None` when none.
fn mask_of<T: Copy + Into<f64>>(
    w: u32,
    h: u32,
    samples: &[T],
    channels: usize,
    alpha: bool,
    value: Option<f64>,
) -> Option<NoDataMask> {
    let colour = if alpha { channels - 1 } else { channels };
    let equal = |s: T| {
        let s: f64 = s.into();
        value.is_some_and(|v| s == v || (v.is_nan() && s.is_nan()))
    };
    let nodata = |px: &[T]| {
        let transparent = alpha && px.last().is_some_and(|&a| a.into() == 0.0);
        transparent || px.iter().take(colour).all(|&s| equal(s))
    };
    if !samples.chunks_exact(channels).any(nodata) {
        return None;
    }
    let at = |x: u32, y: u32| {
        let i = (y as usize * w as usize + x as usize) * channels;
        samples.get(i..i + channels).is_some_and(nodata)
    };
    Some(NoDataMask::from_fn(w, h, at))
}

/// Decodes a reference image (PNG, JPEG, TIFF, ... as the `image` crate
/// reads them) into RGB pixels and its no-data mask (alpha 0, and for a
/// losslessly coded TIFF its declared no-data value; a lossy one's is
/// ignored, see [`crate::geo::georef::NoDataValue::lossy`]). `what` names it in errors.
///
/// Errors: undecodable bytes or a malformed no-data tag ([`Error::BadInput`]);
/// a TIFF holding an internal mask image ([`crate::geo::georef::tiff_has_mask_image`],
/// [`Error::Unsupported`]: the mask is not read, and its pixels without data
/// would be described as ground).
pub fn decode_reference_image(bytes: &[u8], what: &str) -> Result<(RgbImage, Option<NoDataMask>)> {
    let dynamic = image::load_from_memory(bytes)
        .map_err(|e| Error::bad_input(what, format!("cannot decode: {e}")))?;
    let is_tiff = [b"II*\0", b"MM\0*", b"II+\0", b"MM\0+"].iter().any(|m| bytes.starts_with(*m));
    if is_tiff && crate::geo::georef::tiff_has_mask_image(bytes).context(what)? {
        return Err(masked_tiff_error(what));
    }
    let declared =
        if is_tiff { crate::geo::georef::geotiff_nodata(bytes).context(what)? } else { None };
    let nodata_value = declared.filter(|n| !n.lossy).map(|n| n.value);
    let mask = NoDataMask::of_image(&dynamic, nodata_value);
    Ok((dynamic.to_rgb8(), mask))
}

/// The refusal of a TIFF with an internal mask image (`what` names it).
pub(crate) fn masked_tiff_error(what: &str) -> Error {
    Error::unsupported(
        what,
        format!(
            "it holds an internal no-data mask (a TIFF mask image, as GDAL writes), which is \
             not read: its pixels without data would be described as ground. {}",
            crate::geo::georef::MASK_TO_ALPHA_HINT
        ),
    )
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
/// Errors: as [`describe_reference_tiles`].
pub fn describe_reference_image(
    extractor: &Extractor,
    image: &RgbImage,
    nodata: Option<&NoDataMask>,
    georef: &TileGeoref,
    region: &str,
    stem: &str,
    tiling: &TilingInfo,
) -> Result<Vec<TileInput>> {
    let mut out = Vec::new();
    let source = ReferenceImage::whole(image, nodata, georef, region, stem);
    describe_reference_tiles(extractor, &source, tiling, 1, None, &mut |t| {
        out.extend(t);
        Ok(())
    })?;
    Ok(out)
}

/// One georeferenced reference image to be cut into tiles: the whole of
/// it, or a window of its rows ([`crate::region::window`]).
#[derive(Clone, Copy)]
pub struct ReferenceImage<'a> {
    /// Its pixels: the whole image, or the window at `origin`.
    pub image: &'a RgbImage,
    /// The pixels of `image` without data (see the module docs).
    pub nodata: Option<&'a NoDataMask>,
    /// The whole image's georeference.
    pub georef: &'a TileGeoref,
    /// The region it belongs to.
    pub region: &'a str,
    /// The file stem that names its tiles.
    pub stem: &'a str,
    /// Where `image`'s top-left pixel lies in the whole image, `[x, y]`.
    pub origin: [u32; 2],
}

impl<'a> ReferenceImage<'a> {
    /// The whole of `image` (georeferenced by `georef`).
    pub fn whole(
        image: &'a RgbImage,
        nodata: Option<&'a NoDataMask>,
        georef: &'a TileGeoref,
        region: &'a str,
        stem: &'a str,
    ) -> ReferenceImage<'a> {
        ReferenceImage { image, nodata, georef, region, stem, origin: [0, 0] }
    }

    /// `rect` (whole-image pixels) in the pixels of `image`; `None` when it
    /// does not lie inside the window.
    fn local(&self, rect: &TileRect) -> Option<TileRect> {
        let [ox, oy] = self.origin;
        let (x0, y0) = (rect.x0.checked_sub(ox)?, rect.y0.checked_sub(oy)?);
        let inside =
            x0 + rect.width <= self.image.width() && y0 + rect.height <= self.image.height();
        inside.then_some(TileRect { x0, y0, ..*rect })
    }
}

/// Describes the tiles of `source` cut per `tiling`, handing each planned
/// tile to `emit` in plan order: `Some(record)`, or `None` for a tile left
/// out for its no-data share ([`MAX_TILE_NODATA_FRACTION`]). An error from
/// `emit` (a cancel) stops the cut and is returned.
///
/// `threads` tiles are described at once, each on its own thread (native
/// builds; the WebAssembly build has no threads and describes one at a
/// time). The network is deterministic, so the records, and their order,
/// are the same whatever the count. `only`: just these of the planned
/// tiles (indices in plan order; a build's part).
///
/// Errors: a size mismatch (image, mask, georeference) or an unusable
/// georeference ([`Error::BadInput`]), network failures, `emit`'s errors.
pub fn describe_reference_tiles(
    extractor: &Extractor,
    source: &ReferenceImage,
    tiling: &TilingInfo,
    threads: usize,
    only: Option<std::ops::Range<usize>>,
    emit: &mut dyn FnMut(Option<TileInput>) -> Result<()>,
) -> Result<()> {
    let ReferenceImage { image, nodata, georef, region, stem, origin } = *source;
    let (w, h) = image.dimensions();
    let fits = u64::from(origin[0]) + u64::from(w) <= u64::from(georef.width)
        && u64::from(origin[1]) + u64::from(h) <= u64::from(georef.height);
    let whole = origin == [0, 0] && (w, h) == (georef.width, georef.height);
    let sizes_agree = fits
        && (whole || w == georef.width)
        && nodata.is_none_or(|m| (m.width, m.height) == (w, h));
    if !sizes_agree {
        return Err(Error::bad_input(
            format!("{region}/{stem}"),
            "image size differs from its georeference or no-data mask",
        ));
    }
    let gsd = georef.ground_sample_distance_m().with_context(|| format!("{region}/{stem}"))?;
    let all = plan_tiles((georef.width, georef.height), gsd, tiling.tile_side_m, tiling.overlap)?;
    let rects = match only {
        Some(r) => all.get(r.start.min(all.len())..r.end.min(all.len())).unwrap_or(&[]),
        None => &all[..],
    };
    let one = |rect: &TileRect| -> Result<Option<TileInput>> {
        let local = source.local(rect).ok_or_else(|| {
            Error::internal(format!("{region}/{stem}"), "a planned tile outside the window read")
        })?;
        if nodata.is_some_and(|m| m.fraction_in(&local) > MAX_TILE_NODATA_FRACTION) {
            return Ok(None);
        }
        describe_tile(extractor, source, rect, &local, gsd, tiling).map(Some)
    };
    for group in rects.chunks(threads.max(1)) {
        for tile in crate::parallel::map_in_order(group, threads, &one) {
            emit(tile?)?;
        }
    }
    Ok(())
}

/// The record of the tile `rect` of `source` (whole-image pixels; `local`:
/// the same in the pixels of `source.image`; ground sample distance `gsd` m).
fn describe_tile(
    extractor: &Extractor,
    source: &ReferenceImage,
    rect: &TileRect,
    local: &TileRect,
    gsd: f64,
    tiling: &TilingInfo,
) -> Result<TileInput> {
    let name = format!("{}/{}@{},{}", source.region, source.stem, rect.x0, rect.y0);
    let crop = crop_painted(source.image, source.nodata, local);
    let mut f = extractor.describe_tile(&crop, 0).with_context(|| &name)?;
    let input_px = f64::from(extractor.input_size().0.max(1));
    let radius = NODATA_MARGIN_NET_PX * f64::from(rect.width.max(rect.height)) / input_px;
    f.keypoints =
        keep_away_from_nodata(f.keypoints, source.nodata, local, radius, tiling.max_keypoints);
    let side_m = f64::from(rect.width.max(rect.height)) * gsd;
    Ok(TileInput {
        region: source.region.to_owned(),
        georef: crop_georef(source.georef, rect, name.clone())?,
        network_gsd_m: side_m / f64::from(extractor.input_size().0),
        global: f.global,
        keypoints: f.keypoints.positions,
        scores: f.keypoints.scores,
        descriptors: f.keypoints.descriptors,
        image: display_jpeg(&crop)?,
        image_mime: "image/jpeg".into(),
    })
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

    /// A TIFF of `pixels` (RGB, 8 bits, `w × h`) with `nodata` as its
    /// GDAL_NODATA tag when given.
    fn rgb_tiff(w: u32, h: u32, pixels: &[u8], nodata: Option<&str>) -> Vec<u8> {
        use tiff::encoder::{colortype::RGB8, TiffEncoder};
        let mut out = std::io::Cursor::new(Vec::new());
        let mut enc = TiffEncoder::new(&mut out).unwrap();
        let mut img = enc.new_image::<RGB8>(w, h).unwrap();
        if let Some(v) = nodata {
            img.encoder().write_tag(tiff::tags::Tag::GdalNodata, v).unwrap();
        }
        img.write_data(pixels).unwrap();
        out.into_inner()
    }

    #[test]
    fn a_tiff_nodata_value_marks_the_pixels_whose_every_band_holds_it() {
        let (w, h) = (8u32, 6u32);
        let mut px = [10u8, 20, 30].repeat((w * h) as usize);
        let set = |px: &mut Vec<u8>, x: u32, y: u32, v: [u8; 3]| {
            let i = 3 * (y * w + x) as usize;
            px[i..i + 3].copy_from_slice(&v);
        };
        set(&mut px, 1, 1, [0, 0, 0]);
        set(&mut px, 2, 1, [0, 0, 5]);
        set(&mut px, 7, 5, [0, 0, 0]);
        let (img, mask) = decode_reference_image(&rgb_tiff(w, h, &px, Some("0")), "t").unwrap();
        assert_eq!(img.dimensions(), (w, h));
        let m = mask.expect("a mask");
        assert_eq!(m.count(0, 0, w, h), 2);
        assert_eq!(m.count(1, 1, 2, 2), 1);
        assert_eq!(m.count(2, 1, 3, 2), 0, "one band off the value is data");
        assert_eq!(m.count(7, 5, 8, 6), 1);
        // The same pixels without the tag, with another value, or with a value no 8-bit
        // sample can hold: every pixel has data.
        assert!(decode_reference_image(&rgb_tiff(w, h, &px, None), "t").unwrap().1.is_none());
        assert!(decode_reference_image(&rgb_tiff(w, h, &px, Some("7")), "t").unwrap().1.is_none());
        let odd = rgb_tiff(w, h, &px, Some("-9999"));
        assert!(decode_reference_image(&odd, "t").unwrap().1.is_none());
        let e = decode_reference_image(&rgb_tiff(w, h, &px, Some("none")), "t").unwrap_err();
        assert_eq!(e.kind(), crate::error::ErrorKind::BadInput);
        assert!(e.to_string().contains("42113"), "{e}");
        // The same file marked JPEG-coded (only the Compression entry patched): its value is
        // declared lossy, and the reference decoder would ignore it.
        let mut jpeg = rgb_tiff(w, h, &px, Some("0"));
        let entry = [3u8, 1, 3, 0, 1, 0, 0, 0];
        let at = jpeg.windows(8).position(|x| x == entry).expect("Compression entry") + 8;
        jpeg[at] = 7;
        let declared = crate::geo::georef::geotiff_nodata(&jpeg).unwrap();
        assert_eq!(declared, Some(crate::geo::georef::NoDataValue { value: 0.0, lossy: true }));
        let plain = crate::geo::georef::geotiff_nodata(&rgb_tiff(w, h, &px, Some(" 0 "))).unwrap();
        assert_eq!(plain, Some(crate::geo::georef::NoDataValue { value: 0.0, lossy: false }));
        // A PNG of the same pixels has no tag to read.
        let mut png = std::io::Cursor::new(Vec::new());
        RgbImage::from_raw(w, h, px).unwrap().write_to(&mut png, image::ImageFormat::Png).unwrap();
        assert!(decode_reference_image(png.get_ref(), "t").unwrap().1.is_none());
    }

    /// A TIFF of an 8 × 6 RGB image followed by a 4 × 3 grey one whose
    /// NewSubfileType is `second_kind` (1: an overview, 4: a mask).
    fn tiff_with_second_image(second_kind: u32) -> Vec<u8> {
        use tiff::encoder::{colortype, TiffEncoder};
        let mut out = std::io::Cursor::new(Vec::new());
        let mut enc = TiffEncoder::new(&mut out).unwrap();
        enc.write_image::<colortype::RGB8>(8, 6, &[90u8; 8 * 6 * 3]).unwrap();
        let mut second = enc.new_image::<colortype::Gray8>(4, 3).unwrap();
        second.encoder().write_tag(tiff::tags::Tag::NewSubfileType, second_kind).unwrap();
        second.write_data(&[255u8; 12]).unwrap();
        out.into_inner()
    }

    #[test]
    fn a_tiff_with_an_internal_mask_is_refused_as_unsupported_and_one_with_an_overview_is_not() {
        let masked = tiff_with_second_image(crate::geo::georef::TIFF_SUBFILE_MASK);
        assert!(crate::geo::georef::tiff_has_mask_image(&masked).unwrap());
        let e = decode_reference_image(&masked, "ortho.tif").unwrap_err();
        assert_eq!(e.kind(), crate::error::ErrorKind::Unsupported, "{e}");
        assert!(e.to_string().contains("ortho.tif") && e.to_string().contains("alpha"), "{e}");
        let overview = tiff_with_second_image(1);
        assert!(!crate::geo::georef::tiff_has_mask_image(&overview).unwrap());
        let (img, mask) = decode_reference_image(&overview, "ortho.tif").unwrap();
        assert_eq!((img.dimensions(), mask.is_none()), ((8, 6), true));
        assert!(
            !crate::geo::georef::tiff_has_mask_image(&rgb_tiff(8, 6, &[1u8; 144], None)).unwrap()
        );
        // Cut short anywhere, the scan answers or errs; it never panics.
        for n in 0..masked.len() {
            let _ = crate::geo::georef::tiff_has_mask_image(&masked[..n]);
        }
    }

    #[test]
    fn nodata_values_match_wide_and_float_samples_and_alpha_still_counts() {
        let grey = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(3, 1, vec![9u16, 65535, 0])
            .unwrap();
        let m = NoDataMask::of_image(&DynamicImage::ImageLuma16(grey), Some(65535.0)).unwrap();
        assert_eq!((m.count(0, 0, 1, 1), m.count(1, 0, 2, 1), m.count(2, 0, 3, 1)), (0, 1, 0));
        let f = image::Rgb32FImage::from_raw(
            2,
            1,
            vec![f32::NAN, f32::NAN, f32::NAN, 0.0, f32::NAN, 0.0],
        )
        .unwrap();
        let m = NoDataMask::of_image(&DynamicImage::ImageRgb32F(f), Some(f64::NAN)).unwrap();
        assert_eq!((m.count(0, 0, 1, 1), m.count(1, 0, 2, 1)), (1, 0));
        let mut rgba = image::RgbaImage::from_pixel(2, 1, image::Rgba([5, 5, 5, 255]));
        rgba.put_pixel(1, 0, image::Rgba([5, 5, 5, 0]));
        let m = NoDataMask::of_image(&DynamicImage::ImageRgba8(rgba.clone()), Some(5.0)).unwrap();
        assert_eq!(m.count(0, 0, 2, 1), 2);
        let m = NoDataMask::of_image(&DynamicImage::ImageRgba8(rgba), Some(0.0)).unwrap();
        assert_eq!((m.count(0, 0, 1, 1), m.count(1, 0, 2, 1)), (0, 1));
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

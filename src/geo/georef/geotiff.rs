//! GeoTIFF georeferences (ModelPixelScale + ModelTiepoint or
//! ModelTransformation, GeoKeys), GDAL no-data values and mask images.

use super::crs::Crs;
use super::tile::{GeoTransform, TileGeoref, NORTH_UP_ROTATION_TOLERANCE};
use crate::error::{excerpt, Error, Result, ResultExt};

/// How a GeoTIFF's raster space relates to its model space (GeoKey 1025).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum RasterType {
    /// Raster (0, 0) is the top-left corner of pixel (0, 0) (the default).
    PixelIsArea,
    /// Raster (0, 0) is the centre of pixel (0, 0).
    PixelIsPoint,
}

/// What [`parse_geotiff`] reads: the image size, its georeference (already
/// converted to the corner-origin [`GeoTransform`]) and the raster type it came in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeoTiffGeoref {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Pixel ↔ CRS mapping in the crate convention.
    pub transform: GeoTransform,
    /// The file's raster type.
    pub raster_type: RasterType,
    /// The value that marks pixels without data (GDAL's `GDAL_NODATA` tag,
    /// 42113), if the file declares one; see [`geotiff_nodata`].
    pub nodata: Option<NoDataValue>,
}

impl GeoTiffGeoref {
    /// The tile named `name`, validated.
    pub fn into_tile(self, name: impl Into<String>) -> Result<TileGeoref> {
        TileGeoref::new(name, self.width, self.height, self.transform)
    }
}

/// TIFF compression codes (tag 259) whose coding is lossy: old-style and
/// new-style JPEG, JPEG 2000, WebP, JPEG XL and DNG lossy JPEG.
pub const LOSSY_TIFF_COMPRESSIONS: [u16; 6] = [6, 7, 34712, 50001, 50002, 34892];

/// A TIFF's declared no-data value (GDAL's `GDAL_NODATA` tag, 42113).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct NoDataValue {
    /// The value every band of a pixel without data holds (may be NaN).
    pub value: f64,
    /// The pixels are lossy-coded ([`LOSSY_TIFF_COMPRESSIONS`]): decoded
    /// values move, so an exact value both misses pixels without data and
    /// hits dark valid ones; the reference decoder ignores a lossy file's
    /// value (reasons in `docs/design.md`, "Reference pixels without data").
    pub lossy: bool,
}

/// The no-data value a TIFF declares in GDAL's `GDAL_NODATA` tag (42113):
/// an ASCII number (`"0"`, `"-9999"`, `"nan"`). `None` for a TIFF without the
/// tag; `BadInput` for a tag that is not one number, or bytes that are not a
/// TIFF.
///
/// GDAL keeps one value for all bands; a pixel is taken as no data when
/// every colour band equals it, as GDAL's warper does by default
/// (`UNIFIED_SRC_NODATA`), so a black pixel of an RGB image with nodata 0
/// is no data and a dark red one is not.
pub fn geotiff_nodata(bytes: &[u8]) -> Result<Option<NoDataValue>> {
    geotiff_nodata_reader(std::io::Cursor::new(bytes))
}

/// [`geotiff_nodata`] of the TIFF `reader` (only its tags are read).
///
/// # Errors
/// As [`geotiff_nodata`].
pub fn geotiff_nodata_reader<R: std::io::Read + std::io::Seek>(
    reader: R,
) -> Result<Option<NoDataValue>> {
    let mut dec = tiff::decoder::Decoder::new(reader).map_err(tiff_err)?;
    read_nodata(&mut dec)
}

fn read_nodata<R: std::io::Read + std::io::Seek>(
    dec: &mut tiff::decoder::Decoder<R>,
) -> Result<Option<NoDataValue>> {
    use tiff::tags::Tag;
    let what = "GeoTIFF GDAL_NODATA tag (42113)";
    let Some(tag) = dec.find_tag(Tag::GdalNodata).map_err(tiff_err)? else {
        return Ok(None);
    };
    let text = tag.into_string().map_err(|_| Error::bad_input(what, "is not ASCII text"))?;
    let trimmed = text.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    let value = trimmed
        .parse::<f64>()
        .map_err(|_| Error::bad_input(what, format!("{} is not a number", excerpt(trimmed))))?;
    let compression = dec.find_tag_unsigned::<u16>(Tag::Compression).map_err(tiff_err)?;
    let lossy = compression.is_some_and(|c| LOSSY_TIFF_COMPRESSIONS.contains(&c));
    Ok(Some(NoDataValue { value, lossy }))
}

/// Bit of the TIFF NewSubfileType tag (254) that marks a transparency mask
/// image (TIFF 6.0 §8), as GDAL writes a dataset's internal no-data mask.
pub const TIFF_SUBFILE_MASK: u32 = 4;

/// How to turn a GDAL no-data mask, which is not read, into an alpha band,
/// which is: the end of the `Unsupported` errors for masked GeoTIFFs.
pub const MASK_TO_ALPHA_HINT: &str = "Write the mask as an alpha band instead \
    (gdal_translate -b 1 -b 2 -b 3 -b mask -colorinterp_4 alpha IN.tif OUT.tif)";

/// At most this many images (IFDs) of a TIFF are looked at for a mask: a
/// GDAL pyramid holds one per overview level and mask, a few dozen at most.
pub const MAX_TIFF_IMAGES_SCANNED: usize = 64;

/// Whether a TIFF holds a transparency mask image (an image whose
/// NewSubfileType has [`TIFF_SUBFILE_MASK`] set), among its first
/// [`MAX_TIFF_IMAGES_SCANNED`] images. Only tags are read; the scan stops,
/// answering `false`, at the first image the decoder cannot parse (the first
/// image's own errors are reported).
pub fn tiff_has_mask_image(bytes: &[u8]) -> Result<bool> {
    tiff_has_mask_image_reader(std::io::Cursor::new(bytes))
}

/// [`tiff_has_mask_image`] of the TIFF `reader` (only its tags are read).
///
/// # Errors
/// As [`tiff_has_mask_image`].
pub fn tiff_has_mask_image_reader<R: std::io::Read + std::io::Seek>(reader: R) -> Result<bool> {
    use tiff::tags::Tag;
    let mut dec = tiff::decoder::Decoder::new(reader).map_err(tiff_err)?;
    for _ in 0..MAX_TIFF_IMAGES_SCANNED {
        let kind = dec.find_tag_unsigned::<u32>(Tag::NewSubfileType).unwrap_or(None);
        if kind.is_some_and(|k| k & TIFF_SUBFILE_MASK != 0) {
            return Ok(true);
        }
        if !dec.more_images() || dec.next_image().is_err() {
            break;
        }
    }
    Ok(false)
}

/// The georeference of the first image of a GeoTIFF (tags only; pixels are not
/// decoded). See [`parse_geotiff_with`].
pub fn parse_geotiff(bytes: &[u8]) -> Result<GeoTiffGeoref> {
    parse_geotiff_with(bytes, None)
}

/// Like [`parse_geotiff`], with `crs_override` replacing the CRS the GeoKeys
/// declare (needed for OrthoLoC, whose local metres are tagged EPSG:4326).
///
/// Reads ModelPixelScale (33550) + one ModelTiepoint (33922), or
/// ModelTransformation (34264), and the GeoKeyDirectory (34735):
/// GTModelType 1024, GTRasterType 1025, GeographicType 2048 (4326 only),
/// GeogAngularUnits 2054 (degree), ProjectedCSType 3072 (UTM or 3857),
/// ProjLinearUnits 3076 (metre). Rotated/sheared, south-up, multi-tiepoint
/// (GCP) and user-defined-CRS files are `Unsupported`; malformed files
/// `BadInput`. The result is validated as a tile; EPSG:4326 coordinates that
/// are not valid degrees produce a `BadInput` naming the override.
pub fn parse_geotiff_with(bytes: &[u8], crs_override: Option<Crs>) -> Result<GeoTiffGeoref> {
    parse_geotiff_reader(std::io::Cursor::new(bytes), crs_override)
}

fn tiff_err(e: tiff::TiffError) -> Error {
    match e {
        tiff::TiffError::UnsupportedError(u) => Error::unsupported("GeoTIFF", u.to_string()),
        tiff::TiffError::LimitsExceeded => {
            Error::bad_input("GeoTIFF", "a tag is larger than the decoder's limit")
        }
        other => Error::bad_input("GeoTIFF", other.to_string()),
    }
}

pub(super) fn parse_geotiff_reader<R: std::io::Read + std::io::Seek>(
    r: R,
    crs_override: Option<Crs>,
) -> Result<GeoTiffGeoref> {
    use tiff::tags::Tag;
    let mut dec = tiff::decoder::Decoder::new(r).map_err(tiff_err)?;
    let (width, height) = dec.dimensions().map_err(tiff_err)?;
    let f64s = |dec: &mut tiff::decoder::Decoder<R>, tag: Tag| -> Result<Option<Vec<f64>>> {
        match dec.find_tag(tag).map_err(tiff_err)? {
            Some(v) => v.into_f64_vec().map(Some).map_err(tiff_err),
            None => Ok(None),
        }
    };
    let scale = f64s(&mut dec, Tag::ModelPixelScaleTag)?;
    let tie = f64s(&mut dec, Tag::ModelTiepointTag)?;
    let matrix = f64s(&mut dec, Tag::ModelTransformationTag)?;
    let keys = match dec.find_tag(Tag::GeoKeyDirectoryTag).map_err(tiff_err)? {
        Some(v) => Some(v.into_u16_vec().map_err(tiff_err)?),
        None => None,
    };
    let keys = match keys {
        Some(k) => parse_geokeys(&k)?,
        None if crs_override.is_some() => GeoKeys::default(),
        None => {
            return Err(Error::bad_input(
                "GeoTIFF",
                "no GeoKeyDirectory tag (34735): not a GeoTIFF",
            ));
        }
    };
    let raster_type = match keys.raster_type {
        None | Some(1) => RasterType::PixelIsArea,
        Some(2) => RasterType::PixelIsPoint,
        Some(v) => {
            return Err(Error::bad_input(
                "GeoTIFF GTRasterTypeGeoKey",
                format!("{v} is not 1 or 2"),
            ))
        }
    };
    let declared = keys.crs();
    let crs = match crs_override {
        Some(c) => c,
        None => declared?,
    };
    let (x00, y00, sx, sy) = raster_origin(scale.as_deref(), tie.as_deref(), matrix.as_deref())?;
    let (origin_x, origin_y) = match raster_type {
        RasterType::PixelIsArea => (x00, y00),
        RasterType::PixelIsPoint => (x00 - 0.5 * sx, y00 + 0.5 * sy),
    };
    let transform = GeoTransform { crs, origin_x, origin_y, pixel_width: sx, pixel_height: sy };
    let nodata = read_nodata(&mut dec)?;
    let g = GeoTiffGeoref { width, height, transform, raster_type, nodata };
    if let Err(e) = TileGeoref::new("", width, height, transform) {
        if crs == Crs::Wgs84 && crs_override.is_none() {
            let c = TileGeoref { name: String::new(), width, height, transform }.corners_crs();
            return Err(Error::bad_input(
                "GeoTIFF",
                format!(
                    "it is tagged EPSG:4326 but spans x {:.6}..{:.6}, y {:.6}..{:.6}, which are not valid \
                     lon/lat degrees; if it is in a local metric frame mislabelled as EPSG:4326 (OrthoLoC \
                     does this), read it with a CRS override of LOCAL ({e})",
                    c[0][0], c[1][0], c[2][1], c[0][1]
                ),
            ));
        }
        return Err(e.context("GeoTIFF"));
    }
    Ok(g)
}

/// Model coordinates of raster (0, 0) and the two pixel sizes.
fn raster_origin(
    scale: Option<&[f64]>,
    tie: Option<&[f64]>,
    matrix: Option<&[f64]>,
) -> Result<(f64, f64, f64, f64)> {
    if let Some(m) = matrix {
        let &[a, b, _, d, e, f, _, h, ..] = m else {
            return Err(Error::bad_input(
                "GeoTIFF ModelTransformationTag",
                format!("{} values, need 16", m.len()),
            ));
        };
        if m.len() != 16 {
            return Err(Error::bad_input(
                "GeoTIFF ModelTransformationTag",
                format!("{} values, need 16", m.len()),
            ));
        }
        if a == 0.0 || f == 0.0 {
            return Err(Error::bad_input(
                "GeoTIFF ModelTransformationTag",
                format!("pixel size ({a}, {f}): a pixel of no width or height is not a raster"),
            ));
        }
        let tol = NORTH_UP_ROTATION_TOLERANCE * libm::fmax(libm::fabs(a), libm::fabs(f));
        if libm::fabs(b) > tol || libm::fabs(e) > tol {
            return Err(Error::unsupported(
                "GeoTIFF ModelTransformationTag",
                "rotated or sheared rasters are not supported (north-up only)",
            ));
        }
        if !(a > 0.0 && f < 0.0) {
            return Err(Error::unsupported(
                "GeoTIFF ModelTransformationTag",
                format!("pixel size ({a}, {f}) is not north-up (need x > 0, y < 0)"),
            ));
        }
        return Ok((d, h, a, -f));
    }
    let (Some(s), Some(t)) = (scale, tie) else {
        return Err(Error::bad_input(
            "GeoTIFF",
            "needs ModelPixelScaleTag (33550) with ModelTiepointTag (33922), or ModelTransformationTag (34264)",
        ));
    };
    let &[sx, sy, ..] = s else {
        return Err(Error::bad_input(
            "GeoTIFF ModelPixelScaleTag",
            format!("{} values, need 3", s.len()),
        ));
    };
    if t.len() != 6 {
        let what = "GeoTIFF ModelTiepointTag";
        return Err(if t.len() > 6 && t.len() % 6 == 0 {
            Error::unsupported(
                what,
                format!("{} tie points (ground-control-point rasters need warping)", t.len() / 6),
            )
        } else {
            Error::bad_input(what, format!("{} values, need 6", t.len()))
        });
    }
    if !(sx > 0.0 && sy > 0.0) {
        return Err(Error::unsupported(
            "GeoTIFF ModelPixelScaleTag",
            format!("scale ({sx}, {sy}) is not positive (south-up or mirrored rasters are not supported)"),
        ));
    }
    let (i, j, x, y) = (t[0], t[1], t[3], t[4]);
    Ok((x - i * sx, y + j * sy, sx, sy))
}

#[derive(Default)]
struct GeoKeys {
    model_type: Option<u16>,
    raster_type: Option<u16>,
    geographic: Option<u16>,
    angular_units: Option<u16>,
    projected: Option<u16>,
    linear_units: Option<u16>,
}

fn parse_geokeys(k: &[u16]) -> Result<GeoKeys> {
    let what = "GeoTIFF GeoKeyDirectoryTag";
    let &[version, _, _, n, ..] = k else {
        return Err(Error::bad_input(
            what,
            format!("{} values, shorter than its 4-value header", k.len()),
        ));
    };
    if version != 1 {
        return Err(Error::unsupported(
            what,
            format!("key directory version {version}, expected 1"),
        ));
    }
    let n = usize::from(n);
    let entries = k.get(4..4 + 4 * n).ok_or_else(|| {
        Error::bad_input(
            what,
            format!("declares {n} keys but holds {}", k.len().saturating_sub(4) / 4),
        )
    })?;
    let mut g = GeoKeys::default();
    for e in entries.chunks_exact(4) {
        let (id, loc, value) = (e[0], e[1], e[3]);
        if loc != 0 {
            continue;
        }
        match id {
            1024 => g.model_type = Some(value),
            1025 => g.raster_type = Some(value),
            2048 => g.geographic = Some(value),
            2054 => g.angular_units = Some(value),
            3072 => g.projected = Some(value),
            3076 => g.linear_units = Some(value),
            _ => {}
        }
    }
    Ok(g)
}

impl GeoKeys {
    fn crs(&self) -> Result<Crs> {
        let what = "GeoTIFF CRS";
        const USER_DEFINED: u16 = 32767;
        let projected = match self.model_type {
            Some(1) => true,
            Some(2) => false,
            Some(3) => return Err(Error::unsupported(what, "geocentric (GTModelType 3) rasters")),
            Some(v) => {
                return Err(Error::bad_input(
                    what,
                    format!("GTModelTypeGeoKey {v} is not 1, 2 or 3"),
                ))
            }
            None => self.projected.is_some(),
        };
        if projected {
            match self.projected {
                None | Some(USER_DEFINED) => Err(Error::unsupported(
                    what,
                    "user-defined or missing ProjectedCSTypeGeoKey (3072): only EPSG-coded CRSs are supported",
                )),
                Some(code) => {
                    if let Some(u) = self.linear_units.filter(|&u| u != 9001) {
                        return Err(Error::unsupported(what, format!("linear unit EPSG:{u}, only metre (9001)")));
                    }
                    Crs::from_epsg(u32::from(code)).context(what)
                }
            }
        } else {
            if let Some(u) = self.angular_units.filter(|&u| u != 9102) {
                return Err(Error::unsupported(
                    what,
                    format!("angular unit EPSG:{u}, only degree (9102)"),
                ));
            }
            match self.geographic {
                Some(4326) => Ok(Crs::Wgs84),
                Some(code) => {
                    Err(Error::unsupported(what, format!("geographic CRS {code}: only EPSG:4326")))
                }
                None => Err(Error::unsupported(what, "no GeographicTypeGeoKey (2048)")),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;
    use crate::geo::georef::tile::fixtures::utm15;

    /// A minimal little-endian TIFF: one 1×1 8-bit strip and the given extra
    /// tags as (tag, type, values as f64 bits or u16s).
    fn tiff_bytes(width: u32, height: u32, extra: &[(u16, Vec<f64>)], keys: &[u16]) -> Vec<u8> {
        let mut entries: Vec<(u16, u16, u32, Vec<u8>)> = vec![
            (256, 4, 1, width.to_le_bytes().to_vec()),
            (257, 4, 1, height.to_le_bytes().to_vec()),
            (258, 3, 1, 8u16.to_le_bytes().to_vec()),
            (259, 3, 1, 1u16.to_le_bytes().to_vec()),
            (262, 3, 1, 1u16.to_le_bytes().to_vec()),
            (273, 4, 1, vec![8, 0, 0, 0]),
            (277, 3, 1, 1u16.to_le_bytes().to_vec()),
            (278, 4, 1, height.to_le_bytes().to_vec()),
            (279, 4, 1, (width * height).to_le_bytes().to_vec()),
        ];
        for (tag, vals) in extra {
            entries.push((
                *tag,
                12,
                vals.len() as u32,
                vals.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ));
        }
        if !keys.is_empty() {
            entries.push((
                34735,
                3,
                keys.len() as u32,
                keys.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ));
        }
        entries.sort_by_key(|e| e.0);
        let pixels = (width * height) as usize;
        let ifd_at = 8 + pixels + (pixels % 2);
        let mut out = b"II*\0".to_vec();
        out.extend((ifd_at as u32).to_le_bytes());
        out.extend(vec![0u8; ifd_at - 8]);
        let data_at = ifd_at + 2 + 12 * entries.len() + 4;
        let mut data: Vec<u8> = Vec::new();
        out.extend((entries.len() as u16).to_le_bytes());
        for (tag, ty, n, bytes) in &entries {
            out.extend(tag.to_le_bytes());
            out.extend(ty.to_le_bytes());
            out.extend(n.to_le_bytes());
            if bytes.len() <= 4 {
                let mut b = bytes.clone();
                b.resize(4, 0);
                out.extend(b);
            } else {
                out.extend(((data_at + data.len()) as u32).to_le_bytes());
                data.extend(bytes);
            }
        }
        out.extend([0u8; 4]);
        out.extend(data);
        out
    }

    const UTM15_KEYS: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32615];

    #[test]
    fn geotiff_scale_tiepoint_and_raster_types() {
        let scale = (33550, vec![0.5, 0.25, 0.0]);
        let tie = (33922, vec![0.0, 0.0, 0.0, 576667.0, 5188223.0, 0.0]);
        let g =
            parse_geotiff(&tiff_bytes(4, 2, &[scale.clone(), tie.clone()], &UTM15_KEYS)).unwrap();
        assert_eq!((g.width, g.height, g.raster_type), (4, 2, RasterType::PixelIsArea));
        assert_eq!(
            g.transform,
            GeoTransform::new(utm15(), 576667.0, 5188223.0, 0.5, 0.25).unwrap()
        );
        // PixelIsPoint: tie point is the centre of pixel (0,0)
        let mut keys = UTM15_KEYS;
        keys[11] = 2;
        let g = parse_geotiff(&tiff_bytes(4, 2, &[scale.clone(), tie.clone()], &keys)).unwrap();
        assert_eq!(g.raster_type, RasterType::PixelIsPoint);
        assert_eq!(g.transform.pixel_to_crs([0.0, 0.0]), [576667.0, 5188223.0]);
        // tie point at raster (2, 1) instead of (0, 0)
        let tie2 = (33922, vec![2.0, 1.0, 0.0, 576668.0, 5188222.75, 0.0]);
        let g = parse_geotiff(&tiff_bytes(4, 2, &[scale.clone(), tie2], &UTM15_KEYS)).unwrap();
        assert_eq!((g.transform.origin_x, g.transform.origin_y), (576667.0, 5188223.0));
        // ModelTransformation
        let m = vec![
            0.5, 0.0, 0.0, 576667.0, 0.0, -0.25, 0.0, 5188223.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            1.0,
        ];
        let g = parse_geotiff(&tiff_bytes(4, 2, &[(34264, m.clone())], &UTM15_KEYS)).unwrap();
        assert_eq!(
            g.transform,
            GeoTransform::new(utm15(), 576667.0, 5188223.0, 0.5, 0.25).unwrap()
        );
        let mut rot = m.clone();
        rot[1] = 0.01;
        let e = parse_geotiff(&tiff_bytes(4, 2, &[(34264, rot)], &UTM15_KEYS)).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Unsupported);
    }

    #[test]
    fn geotiff_errors_not_panics() {
        let scale = (33550, vec![0.5, 0.25, 0.0]);
        let tie = (33922, vec![0.0, 0.0, 0.0, 576667.0, 5188223.0, 0.0]);
        let kind = |extra: &[(u16, Vec<f64>)], keys: &[u16]| {
            parse_geotiff(&tiff_bytes(4, 2, extra, keys)).unwrap_err().kind()
        };
        assert_eq!(kind(&[scale.clone(), tie.clone()], &[]), ErrorKind::BadInput);
        assert_eq!(kind(std::slice::from_ref(&scale), &UTM15_KEYS), ErrorKind::BadInput);
        assert_eq!(
            kind(&[(33550, vec![0.5, -0.25, 0.0]), tie.clone()], &UTM15_KEYS),
            ErrorKind::Unsupported
        );
        let two_ties = (33922, [tie.1.clone(), tie.1.clone()].concat());
        assert_eq!(kind(&[scale.clone(), two_ties], &UTM15_KEYS), ErrorKind::Unsupported);
        assert_eq!(kind(&[scale.clone(), (33922, vec![0.0; 5])], &UTM15_KEYS), ErrorKind::BadInput);
        let mut k = UTM15_KEYS;
        k[15] = 32767;
        assert_eq!(kind(&[scale.clone(), tie.clone()], &k), ErrorKind::Unsupported);
        k[15] = 2056;
        assert_eq!(kind(&[scale.clone(), tie.clone()], &k), ErrorKind::Unsupported);
        assert_eq!(kind(&[scale.clone(), tie.clone()], &[1, 1, 0, 9]), ErrorKind::BadInput);
        assert_eq!(kind(&[scale.clone(), tie.clone()], &[1, 1]), ErrorKind::BadInput);
        // EPSG:4326 tagged local metres (OrthoLoC) → BadInput with a hint; override works
        let wgs = [1u16, 1, 0, 2, 1024, 0, 1, 2, 2048, 0, 1, 4326];
        let ortho =
            [(33550, vec![0.18, 0.18, 0.0]), (33922, vec![0.0, 0.0, 0.0, -92.8, 92.8, 0.0])];
        let bytes = tiff_bytes(1024, 1, &ortho, &wgs);
        let e = parse_geotiff(&bytes).unwrap_err();
        assert!(e.kind() == ErrorKind::BadInput && e.to_string().contains("LOCAL"), "{e}");
        let g = parse_geotiff_with(&bytes, Some(Crs::LocalMetric)).unwrap();
        assert_eq!(g.transform.crs, Crs::LocalMetric);
        // garbage and truncations
        let good = tiff_bytes(4, 2, &[scale, tie], &UTM15_KEYS);
        assert!(parse_geotiff(&good).is_ok());
        for n in 0..good.len() {
            let _ = parse_geotiff(&good[..n]);
        }
        for i in 0..good.len() {
            let mut b = good.clone();
            b[i] ^= 0xA5;
            let _ = parse_geotiff(&b);
        }
        assert!(parse_geotiff(b"not a tiff at all").is_err());
    }
}

//! The entry points: a photo's metadata without its pixels, and the decoded,
//! upright RGB photo.

use std::io::Cursor;

use super::container::{scan, Container, ImageFormat};
use super::dji_xmp::{parse_dji_xmp, DjiXmp, MAX_XMP_BYTES};
use super::exif::{exif_tags, parse_exif, GpsFix};
use super::jpeg::{jpeg_scan_end, unsupported_jpeg_process, ScanEnd};
use super::limits::{Limits, PROGRESSIVE_COEFFICIENT_BYTES_PER_PIXEL};
use crate::error::{Error, Result};

/// What a photo's header, EXIF and XMP say, read without decoding pixels.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PhotoMetadata {
    /// Container format, from the magic bytes.
    pub format: ImageFormat,
    /// Width in pixels as displayed, i.e. after [`PhotoMetadata::orientation`]
    /// (the stored height for orientations 5–8).
    pub width: u32,
    /// Height in pixels as displayed, after orientation.
    pub height: u32,
    /// EXIF Orientation, 1..=8; 1 when absent or invalid.
    pub orientation: u16,
    /// EXIF GPS position, `None` when absent or invalid.
    pub gps: Option<GpsFix>,
    /// EXIF FocalLength, millimetres.
    pub focal_length_mm: Option<f64>,
    /// EXIF FocalLengthIn35mmFilm, millimetres (35 mm-equivalent).
    pub focal_35mm_mm: Option<f64>,
    /// EXIF Make, trimmed.
    pub make: Option<String>,
    /// EXIF Model, trimmed.
    pub model: Option<String>,
    /// EXIF DateTimeOriginal as written (`YYYY:MM:DD HH:MM:SS`, local time).
    pub datetime_original: Option<String>,
    /// DJI XMP flight record, `None` when the photo has no `drone-dji:` value.
    pub dji: Option<DjiXmp>,
    /// Human-readable notes on metadata that was present but ignored
    /// (corrupt EXIF, out-of-range GPS, oversized XMP, ...), in the order met.
    pub notes: Vec<String>,
}

impl PhotoMetadata {
    /// When the photo was taken: [`PhotoMetadata::datetime_original`] as
    /// `YYYY-MM-DDTHH:MM:SS` ([`capture_time`]), the camera's local clock
    /// (EXIF records no time zone); `None` when absent or malformed.
    pub fn captured(&self) -> Option<String> {
        self.datetime_original.as_deref().and_then(capture_time)
    }
}

/// An EXIF date and time, `YYYY:MM:DD HH:MM:SS` (DateTimeOriginal as
/// written), as ISO 8601 `YYYY-MM-DDTHH:MM:SS` without a zone: EXIF's time is
/// the camera's local clock and says nothing of its time zone.
///
/// `None` unless every field is digits and a real calendar time: year
/// 0001–9999, month 01–12, a day that month has (29 February in leap years
/// only), hour 00–23, minute and second 00–59. The blank and zero forms
/// EXIF allows for an unknown time (`    :  :     :  :  `,
/// `0000:00:00 00:00:00`) are `None`.
///
/// ```
/// use skyloc::imagery::photo::capture_time;
///
/// assert_eq!(capture_time("2016:06:23 16:31:59").as_deref(), Some("2016-06-23T16:31:59"));
/// assert_eq!(capture_time("0000:00:00 00:00:00"), None);
/// assert_eq!(capture_time("2016:02:30 12:00:00"), None);
/// ```
pub fn capture_time(exif: &str) -> Option<String> {
    let b = exif.as_bytes();
    if b.len() != 19 || [b[4], b[7], b[10], b[13], b[16]] != *b":: ::" {
        return None;
    }
    let number = |from: usize, to: usize| -> Option<u32> {
        let digits = &b[from..to];
        digits
            .iter()
            .try_fold(0u32, |n, &d| d.is_ascii_digit().then(|| n * 10 + u32::from(d - b'0')))
    };
    let (year, month, day) = (number(0, 4)?, number(5, 7)?, number(8, 10)?);
    let (hour, minute, second) = (number(11, 13)?, number(14, 16)?, number(17, 19)?);
    let leap = year % 4 == 0 && (year % 100 != 0 || year % 400 == 0);
    let days = match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if leap => 29,
        2 => 28,
        _ => return None,
    };
    let valid = year >= 1 && (1..=days).contains(&day) && hour < 24 && minute < 60 && second < 60;
    valid.then(|| format!("{year:04}-{month:02}-{day:02}T{hour:02}:{minute:02}:{second:02}"))
}

/// A decoded photo: upright 8-bit RGB pixels and its metadata.
#[derive(Clone, Debug)]
pub struct Photo {
    /// Pixels with the EXIF orientation applied (upright as displayed);
    /// alpha dropped, gray expanded, 16-bit scaled to 8-bit.
    pub image: image::RgbImage,
    /// The metadata; its width/height equal `image`'s.
    pub metadata: PhotoMetadata,
}

/// Reads a photo's header dimensions, EXIF and XMP without decoding pixels.
///
/// Enforces `max_bytes`, then `max_dimension` and `max_pixels` on the header's
/// size, before anything else. Errors: [`Error::LimitExceeded`] ("photo bytes",
/// "photo width", "photo height", "photo pixels"), [`Error::BadInput`] for a
/// non-image or a corrupt/truncated header, [`Error::Unsupported`] for a JPEG
/// whose height is deferred to a DNL marker. Corrupt metadata is never an
/// error (see [`PhotoMetadata::notes`]).
///
/// ```
/// use skyloc::imagery::photo::{read_metadata, ImageFormat, Limits};
///
/// let mut png = Vec::new();
/// image::RgbImage::new(4, 3)
///     .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
///     .unwrap();
/// let meta = read_metadata(&png, &Limits::default())?;
/// assert_eq!((meta.format, meta.width, meta.height), (ImageFormat::Png, 4, 3));
/// assert_eq!(meta.orientation, 1);
/// assert!(meta.gps.is_none() && meta.dji.is_none());
/// # Ok::<(), skyloc::Error>(())
/// ```
pub fn read_metadata(bytes: &[u8], limits: &Limits) -> Result<PhotoMetadata> {
    let container = scan(bytes, limits)?;
    Ok(metadata_from(&container))
}

fn metadata_from(container: &Container<'_>) -> PhotoMetadata {
    let mut notes = container.notes.clone();
    let exif = container.exif.and_then(|block| parse_exif(block, &mut notes));
    let tags = exif.as_ref().map(|e| exif_tags(e, &mut notes)).unwrap_or_default();
    let dji = match container.xmp {
        Some(xmp) if xmp.len() > MAX_XMP_BYTES => {
            notes.push(format!(
                "XMP packet of {} bytes is over the {MAX_XMP_BYTES}-byte limit and was ignored",
                xmp.len()
            ));
            None
        }
        Some(xmp) => parse_dji_xmp(xmp),
        None => None,
    };
    let (width, height) = if tags.orientation >= 5 {
        (container.height, container.width)
    } else {
        (container.width, container.height)
    };
    PhotoMetadata {
        format: container.format,
        width,
        height,
        orientation: tags.orientation,
        gps: tags.gps,
        focal_length_mm: tags.focal_length_mm,
        focal_35mm_mm: tags.focal_35mm_mm,
        make: tags.make,
        model: tags.model,
        datetime_original: tags.datetime_original,
        dji,
        notes,
    }
}

/// Decodes a photo to upright 8-bit RGB with limits.
///
/// Runs [`read_metadata`]'s checks first, refuses unsupported JPEG coding
/// processes and truncated JPEG data (no EOI marker) before decoding, checks
/// the estimated peak allocation (decoded buffer, RGB conversion and a
/// rotated copy, plus the JPEG decoder's copy of the input and a
/// progressive JPEG's coefficients) against
/// `max_alloc_bytes`, then decodes with `image`'s own limits
/// (`max_image_width`/`height` = `max_dimension`, `max_alloc`), converts to
/// RGB8 and applies the EXIF orientation (all eight cases).
///
/// Errors: as [`read_metadata`]; [`Error::LimitExceeded`] "photo decoder
/// allocation"; [`Error::BadInput`] with the decoder's reason for corrupt or
/// truncated pixel data; [`Error::Unsupported`] for coding features the
/// decoder does not implement.
///
/// ```
/// use skyloc::imagery::photo::{decode_photo, Limits};
///
/// let mut png = Vec::new();
/// image::RgbImage::from_pixel(4, 3, image::Rgb([10, 20, 30]))
///     .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
///     .unwrap();
/// let photo = decode_photo(&png, &Limits::default())?;
/// assert_eq!(photo.image.dimensions(), (4, 3));
/// assert_eq!(photo.image.get_pixel(0, 0).0, [10, 20, 30]);
/// // A file over the limits is refused before any pixel is decoded.
/// let small = Limits { max_pixels: 11, ..Limits::default() };
/// assert!(decode_photo(&png, &small).is_err());
/// # Ok::<(), skyloc::Error>(())
/// ```
pub fn decode_photo(bytes: &[u8], limits: &Limits) -> Result<Photo> {
    let container = scan(bytes, limits)?;
    let metadata = metadata_from(&container);
    let format = container.format;
    let data_what = format!("{} image data", format.name());
    if let Some(frame) = container.jpeg {
        if let Some(process) = unsupported_jpeg_process(frame.sof_marker) {
            return Err(Error::unsupported(
                "JPEG image",
                format!("{process} coding is not supported"),
            ));
        }
        match jpeg_scan_end(bytes, frame.sos_offset) {
            ScanEnd::Eoi => {}
            ScanEnd::Truncated => {
                return Err(Error::bad_input(
                    data_what,
                    "truncated: the compressed data ends without an end-of-image (EOI) marker",
                ))
            }
            ScanEnd::Corrupt { at, what } => {
                return Err(Error::bad_input(
                    data_what,
                    format!("corrupt: {what} at byte {at} of the compressed data"),
                ))
            }
        }
    }

    let mut image_limits = image::Limits::default();
    image_limits.max_image_width = Some(limits.max_dimension);
    image_limits.max_image_height = Some(limits.max_dimension);
    image_limits.max_alloc = Some(limits.max_alloc_bytes);
    let mut reader = image::ImageReader::with_format(Cursor::new(bytes), format.to_image());
    reader.limits(image_limits);
    let decoder = reader.into_decoder().map_err(|e| map_image_error(e, format, limits))?;

    let (w, h) = image::ImageDecoder::dimensions(&decoder);
    if (w, h) != (container.width, container.height) {
        return Err(Error::bad_input(
            data_what,
            format!(
                "the decoder sees {w} x {h} pixels, the header scan {} x {}",
                container.width, container.height
            ),
        ));
    }
    let decoded = image::ImageDecoder::total_bytes(&decoder);
    let is_rgb8 = image::ImageDecoder::color_type(&decoder) == image::ColorType::Rgb8;
    let pixels = u64::from(w) * u64::from(h);
    let decoder_extra = match container.jpeg {
        Some(frame) if frame.sof_marker == 0xC2 => (bytes.len() as u64)
            .saturating_add(pixels.saturating_mul(PROGRESSIVE_COEFFICIENT_BYTES_PER_PIXEL)),
        Some(_) => bytes.len() as u64,
        None => 0,
    };
    let peak = peak_alloc_estimate(pixels, decoded, is_rgb8, metadata.orientation, decoder_extra);
    if peak > limits.max_alloc_bytes {
        return Err(Error::limit("photo decoder allocation", limits.max_alloc_bytes, peak));
    }
    let dynamic = image::DynamicImage::from_decoder(decoder)
        .map_err(|e| map_image_error(e, format, limits))?;
    let image = orient(dynamic.into_rgb8(), metadata.orientation);
    Ok(Photo { image, metadata })
}

/// Estimated peak bytes of decoding `pixels` pixels into a `decoded`-byte
/// buffer, converting to RGB8 (skipped when already RGB8), rotating (EXIF
/// orientations 5–8 need a second buffer), plus `decoder_extra` held by the
/// decoder throughout (its copy of the input, progressive coefficients).
fn peak_alloc_estimate(
    pixels: u64,
    decoded: u64,
    is_rgb8: bool,
    orientation: u16,
    decoder_extra: u64,
) -> u64 {
    let rgb = pixels.saturating_mul(3);
    let conversion = if is_rgb8 { decoded } else { decoded.saturating_add(rgb) };
    let rotation = if orientation >= 5 { rgb.saturating_mul(2) } else { 0 };
    conversion.max(rotation).saturating_add(decoder_extra)
}

/// Applies EXIF orientation `orientation` (1..=8; others are treated as 1)
/// to stored pixels, giving the upright image.
fn orient(img: image::RgbImage, orientation: u16) -> image::RgbImage {
    let Some(o) = u8::try_from(orientation).ok().and_then(image::metadata::Orientation::from_exif)
    else {
        return img;
    };
    let mut dynamic = image::DynamicImage::ImageRgb8(img);
    dynamic.apply_orientation(o);
    dynamic.into_rgb8()
}

fn map_image_error(e: image::ImageError, format: ImageFormat, limits: &Limits) -> Error {
    use image::error::{ImageError as E, LimitErrorKind};
    let data_what = format!("{} image data", format.name());
    match e {
        // The decoder found invalid data; an input that ended early is an
        // `UnexpectedEof` I/O error below.
        E::Decoding(d) => Error::bad_input(data_what, format!("corrupt: {d}")),
        E::Unsupported(u) => Error::unsupported(format!("{} image", format.name()), u.to_string()),
        E::Limits(l) => match l.kind() {
            LimitErrorKind::DimensionError => Error::limit(
                "photo width or height (decoder)",
                limits.max_dimension.into(),
                u64::from(limits.max_dimension).saturating_add(1),
            ),
            LimitErrorKind::InsufficientMemory => Error::limit(
                "photo decoder allocation (the decoder's own request, size not reported)",
                limits.max_alloc_bytes,
                limits.max_alloc_bytes.saturating_add(1),
            ),
            _ => Error::unsupported("photo decoder", format!("cannot enforce the limits: {l}")),
        },
        E::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            Error::bad_input(data_what, format!("truncated: {io}"))
        }
        E::IoError(io) => Error::bad_input(data_what, io.to_string()),
        E::Parameter(p) => Error::bad_input(data_what, p.to_string()),
        E::Encoding(enc) => Error::internal("photo decoder", enc.to_string()),
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capture_time_is_the_exif_time_in_iso_form() {
        for (exif, iso) in [
            ("2016:06:23 16:31:59", "2016-06-23T16:31:59"),
            ("0001:01:01 00:00:00", "0001-01-01T00:00:00"),
            ("9999:12:31 23:59:59", "9999-12-31T23:59:59"),
            ("2024:02:29 12:00:00", "2024-02-29T12:00:00"),
            ("2000:02:29 12:00:00", "2000-02-29T12:00:00"),
        ] {
            assert_eq!(capture_time(exif).as_deref(), Some(iso), "{exif}");
        }
    }

    #[test]
    fn a_malformed_or_impossible_capture_time_is_none() {
        for exif in [
            "",
            "    :  :     :  :  ",
            "0000:00:00 00:00:00",
            "2016-06-23 16:31:59",
            "2016:06:23T16:31:59",
            "2016:06:23 16:31",
            "2016:06:23 16:31:59 ",
            "2016:06:23 16:31:59.5",
            "20l6:06:23 16:31:59",
            "2016:6:23 16:31:59 ",
            "+016:06:23 16:31:59",
            "2016:00:23 16:31:59",
            "2016:13:23 16:31:59",
            "2016:06:00 16:31:59",
            "2016:06:31 16:31:59",
            "2023:02:29 12:00:00",
            "1900:02:29 12:00:00",
            "2016:06:23 24:00:00",
            "2016:06:23 16:60:00",
            "2016:06:23 16:31:60",
            "２016:06:23 16:31:5",
        ] {
            assert_eq!(capture_time(exif), None, "{exif:?}");
        }
    }

    #[test]
    fn captured_is_none_without_datetime_original() {
        let mut png = Vec::new();
        image::RgbImage::new(4, 3)
            .write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        let mut meta = read_metadata(&png, &Limits::default()).unwrap();
        assert_eq!((meta.datetime_original.as_deref(), meta.captured()), (None, None));
        meta.datetime_original = Some("2016:06:23 16:31:59".into());
        assert_eq!(meta.captured().as_deref(), Some("2016-06-23T16:31:59"));
        meta.datetime_original = Some("not a time".into());
        assert_eq!(meta.captured(), None);
    }

    #[test]
    fn peak_allocation_counts_conversion_and_rotation() {
        assert_eq!(peak_alloc_estimate(10, 30, true, 1, 0), 30);
        assert_eq!(peak_alloc_estimate(10, 80, false, 1, 5), 115);
        assert_eq!(peak_alloc_estimate(10, 30, true, 6, 0), 60);
    }
}

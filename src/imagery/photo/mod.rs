//! Untrusted photo input: JPEG and PNG with resource limits, EXIF
//! orientation, EXIF GPS and camera tags, and DJI's XMP flight record.
//!
//! Every function here takes the photo's bytes (the caller reads the file)
//! and treats them as hostile: sizes are checked against [`Limits`] from the
//! container header *before* any pixel is decoded, every parse is bounded and
//! linear in the input, and no byte string makes them panic.
//!
//! Metadata is advisory. A photo whose EXIF or XMP is corrupt or out of range
//! still decodes and still localizes: the affected fields are `None` and
//! [`PhotoMetadata::notes`] says why. Only the image itself (format, header,
//! pixel data) can make [`read_metadata`] or [`decode_photo`] fail.

use std::io::Cursor;

use crate::error::{Error, Result};

/// Default [`Limits::max_bytes`]: 64 MiB. Drone JPEGs are 3–25 MB (a 48 MP
/// DJI JPEG is about 20 MB); a PNG of [`DEFAULT_MAX_PIXELS`] RGB pixels
/// compresses to well under this.
pub const DEFAULT_MAX_BYTES: u64 = 64 * 1024 * 1024;

/// Default [`Limits::max_pixels`]: 60 million pixels (width × height from the
/// header). Current 48 MP DJI sensors (8064 × 6048 = 48.8 MP, Mavic 3 /
/// Mini 4 Pro / Air 3) pass; a 100 MP image (e.g. 12 000 × 8 334) is refused.
pub const DEFAULT_MAX_PIXELS: u64 = 60_000_000;

/// Default [`Limits::max_dimension`]: 16 384 pixels for either side, above any
/// drone sensor's long side (8064 px) and within what GPUs and browsers
/// handle as one texture.
pub const DEFAULT_MAX_DIMENSION: u32 = 16_384;

/// Default [`Limits::max_alloc_bytes`]: 512 MiB, the `image` crate's own
/// default decoder allocation cap. A 60 MP 8-bit photo needs 360 MB at peak
/// (decoded RGB plus a rotated copy); a 60 MP 16-bit RGBA PNG (480 MB decoded
/// plus 180 MB RGB) and a 60 MP progressive JPEG (coefficients, see
/// [`PROGRESSIVE_COEFFICIENT_BYTES_PER_PIXEL`]) are refused.
pub const DEFAULT_MAX_ALLOC_BYTES: u64 = 512 * 1024 * 1024;

/// Bytes per pixel a progressive JPEG decoder holds for DCT coefficients
/// until the last scan: 3 components × 2 bytes (`i16`), an upper bound that
/// ignores chroma subsampling.
pub const PROGRESSIVE_COEFFICIENT_BYTES_PER_PIXEL: u64 = 6;

/// Largest XMP packet parsed, in bytes (1 MiB). A JPEG APP1 segment holds at
/// most 65 533 bytes; larger PNG iTXt packets are ignored with a note.
pub const MAX_XMP_BYTES: usize = 1024 * 1024;

/// Largest EXIF (TIFF) block parsed, in bytes (1 MiB). A JPEG APP1 segment
/// holds at most 65 533 bytes; larger PNG eXIf chunks are ignored with a note.
pub const MAX_EXIF_BYTES: usize = 1024 * 1024;

/// Longest DJI XMP value read, in bytes: DJI writes `+40.10`-style decimals;
/// anything longer is not a number this module accepts.
pub const MAX_XMP_VALUE_BYTES: usize = 64;

/// Longest DJI XMP `DewarpData` value read, in bytes: a date and nine
/// decimals (about 180 bytes as DJI writes them).
pub const MAX_XMP_DEWARP_BYTES: usize = 512;

/// Longest EXIF text value kept (make, model, date), in bytes.
pub const MAX_EXIF_TEXT_BYTES: usize = 256;

/// Largest accepted magnitude of a DJI XMP angle, in degrees. DJI writes
/// yaw in (−180, 180] and pitch/roll in [−90, 90]; a full turn of slack
/// tolerates other writers, larger values are treated as corrupt.
pub const MAX_ABS_ANGLE_DEG: f64 = 360.0;

/// Largest accepted magnitude of an altitude (EXIF GPSAltitude, DJI XMP
/// relative/absolute altitude), in metres: 100 km, far above any UAV.
pub const MAX_ABS_ALTITUDE_M: f64 = 100_000.0;

/// Largest accepted focal length (EXIF FocalLength or the 35 mm equivalent),
/// in millimetres; larger values are treated as corrupt.
pub const MAX_FOCAL_LENGTH_MM: f64 = 10_000.0;

const PNG_SIGNATURE: &[u8; 8] = b"\x89PNG\r\n\x1a\n";
const JPEG_SOI: &[u8; 3] = b"\xff\xd8\xff";
const EXIF_APP1_PREFIX: &[u8] = b"Exif\0\0";
const XMP_APP1_PREFIX: &[u8] = b"http://ns.adobe.com/xap/1.0/\0";
const XMP_PNG_KEYWORD: &[u8] = b"XML:com.adobe.xmp";

/// Resource limits for one untrusted photo. All are inclusive maxima.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Limits {
    /// Largest accepted file, in bytes.
    pub max_bytes: u64,
    /// Largest accepted width × height, in pixels, from the header.
    pub max_pixels: u64,
    /// Largest accepted width and height, each in pixels, from the header.
    pub max_dimension: u32,
    /// Largest estimated peak allocation of decoding, RGB conversion and
    /// orientation together, in bytes; also handed to the `image` decoder as
    /// its own `max_alloc`.
    pub max_alloc_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_bytes: DEFAULT_MAX_BYTES,
            max_pixels: DEFAULT_MAX_PIXELS,
            max_dimension: DEFAULT_MAX_DIMENSION,
            max_alloc_bytes: DEFAULT_MAX_ALLOC_BYTES,
        }
    }
}

/// A photo container format, sniffed from its magic bytes (never from a file
/// name).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageFormat {
    /// JPEG / JFIF / EXIF (`FF D8 FF`).
    Jpeg,
    /// PNG (`89 50 4E 47 0D 0A 1A 0A`).
    Png,
}

impl ImageFormat {
    fn name(self) -> &'static str {
        match self {
            ImageFormat::Jpeg => "JPEG",
            ImageFormat::Png => "PNG",
        }
    }

    fn to_image(self) -> image::ImageFormat {
        match self {
            ImageFormat::Jpeg => image::ImageFormat::Jpeg,
            ImageFormat::Png => image::ImageFormat::Png,
        }
    }
}

/// A GNSS fix from EXIF GPS tags (WGS84).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct GpsFix {
    /// Latitude in degrees, north positive, in [−90, 90].
    pub lat_deg: f64,
    /// Longitude in degrees, east positive, in [−180, 180].
    pub lon_deg: f64,
    /// EXIF GPSAltitude in metres, negative when GPSAltitudeRef says "below
    /// sea level"; the reference surface is whatever the receiver used
    /// (usually the ellipsoid or the geoid, the tag does not say).
    pub altitude_m: Option<f64>,
}

/// DJI's flight record from the `drone-dji:` XMP namespace. Angles are in
/// degrees as DJI writes them: yaw clockwise from north, pitch −90 = nadir.
/// Each field is `None` when absent or not a finite number in range.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct DjiXmp {
    /// `RelativeAltitude`: height above the take-off point, metres.
    pub relative_altitude_m: Option<f64>,
    /// `AbsoluteAltitude`: barometric/GNSS altitude, metres (rough).
    pub absolute_altitude_m: Option<f64>,
    /// `GimbalYawDegree`.
    pub gimbal_yaw_deg: Option<f64>,
    /// `GimbalPitchDegree`.
    pub gimbal_pitch_deg: Option<f64>,
    /// `GimbalRollDegree`.
    pub gimbal_roll_deg: Option<f64>,
    /// `FlightYawDegree`.
    pub flight_yaw_deg: Option<f64>,
    /// `FlightPitchDegree`.
    pub flight_pitch_deg: Option<f64>,
    /// `FlightRollDegree`.
    pub flight_roll_deg: Option<f64>,
    /// `DewarpData`: the lens calibration DJI stores with the photo, without
    /// its date prefix — `fx, fy, cx, cy, k1, k2, p1, p2, k3`: focal lengths
    /// and principal point in pixels of the full-resolution photo, the
    /// principal point measured from the photo centre, then OpenCV's
    /// distortion coefficients. `None` unless all nine are finite numbers
    /// with positive focal lengths.
    pub dewarp_data: Option<[f64; 9]>,
    /// `DewarpFlag`: 1 when the camera has already dewarped the pixels (the
    /// `DewarpData` then describes the lens, not the image), 0 when not.
    pub dewarp_flag: Option<f64>,
}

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

/// A decoded photo: upright 8-bit RGB pixels and its metadata.
#[derive(Clone, Debug)]
pub struct Photo {
    /// Pixels with the EXIF orientation applied (upright as displayed);
    /// alpha dropped, gray expanded, 16-bit scaled to 8-bit.
    pub image: image::RgbImage,
    /// The metadata; its width/height equal `image`'s.
    pub metadata: PhotoMetadata,
}

/// Identifies the container from its magic bytes.
///
/// Errors: [`Error::BadInput`] "not a JPEG or PNG image" naming what was seen
/// (empty input, text, another image format, unknown binary).
pub fn sniff_format(bytes: &[u8]) -> Result<ImageFormat> {
    if bytes.starts_with(PNG_SIGNATURE) {
        return Ok(ImageFormat::Png);
    }
    if bytes.starts_with(JPEG_SOI) {
        return Ok(ImageFormat::Jpeg);
    }
    Err(Error::bad_input("photo", format!("not a JPEG or PNG image: {}", describe_bytes(bytes))))
}

fn describe_bytes(bytes: &[u8]) -> String {
    const OTHER_FORMATS: &[(&[u8], &str)] = &[
        (b"GIF87a", "a GIF image"),
        (b"GIF89a", "a GIF image"),
        (b"II*\0", "a TIFF image"),
        (b"MM\0*", "a TIFF image"),
        (b"BM", "a BMP image"),
        (b"%PDF", "a PDF document"),
        (b"PK\x03\x04", "a ZIP archive"),
        (b"\x1f\x8b", "gzip-compressed data"),
    ];
    if bytes.is_empty() {
        return "the input is empty (0 bytes)".into();
    }
    if PNG_SIGNATURE.starts_with(bytes) || JPEG_SOI.starts_with(bytes) {
        return format!("only {} bytes, a truncated image signature", bytes.len());
    }
    if bytes.len() >= 12 && bytes.get(0..4) == Some(b"RIFF") && bytes.get(8..12) == Some(b"WEBP") {
        return "looks like a WebP image".into();
    }
    if bytes.get(4..8) == Some(b"ftyp") {
        return "looks like a HEIF/AVIF/MP4 file".into();
    }
    for (magic, what) in OTHER_FORMATS {
        if bytes.starts_with(magic) {
            return format!("looks like {what}");
        }
    }
    let head = bytes.get(..512).unwrap_or(bytes);
    let text = match std::str::from_utf8(head) {
        Ok(s) => Some(s),
        // A multi-byte character cut off by the 512-byte window.
        Err(e) if e.error_len().is_none() => {
            head.get(..e.valid_up_to()).and_then(|h| std::str::from_utf8(h).ok())
        }
        Err(_) => None,
    };
    let is_text = text.is_some_and(|s| s.chars().all(|c| !c.is_control() || c.is_whitespace()));
    if is_text {
        return "looks like text".into();
    }
    // The bytes themselves are not shown: an error message must not echo file contents.
    format!("unrecognised binary data ({} bytes, no known image signature)", bytes.len())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct JpegFrame {
    sof_marker: u8,
    sos_offset: usize,
}

#[derive(Debug)]
struct Container<'a> {
    format: ImageFormat,
    width: u32,
    height: u32,
    exif: Option<&'a [u8]>,
    xmp: Option<&'a [u8]>,
    jpeg: Option<JpegFrame>,
    notes: Vec<String>,
}

fn be_u16(bytes: &[u8], at: usize) -> Option<u16> {
    let b = bytes.get(at..at.checked_add(2)?)?;
    Some(u16::from_be_bytes(b.try_into().ok()?))
}

fn be_u32(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at.checked_add(4)?)?;
    Some(u32::from_be_bytes(b.try_into().ok()?))
}

fn jpeg_bad(reason: impl Into<String>) -> Error {
    Error::bad_input("JPEG header", reason)
}

/// Walks the JPEG marker segments from SOI to the first SOS, collecting the
/// frame header, the first EXIF APP1 and the first XMP APP1.
fn scan_jpeg(bytes: &[u8]) -> Result<Container<'_>> {
    let mut pos = 2usize;
    let mut frame: Option<(u8, u16, u16)> = None;
    let mut exif = None;
    let mut xmp = None;
    let mut sos_offset = None;
    while sos_offset.is_none() {
        let Some(&lead) = bytes.get(pos) else {
            return Err(jpeg_bad(format!(
                "truncated: the file ends at byte {pos} before the image data (SOS)"
            )));
        };
        if lead != 0xFF {
            return Err(jpeg_bad(format!(
                "corrupt: expected a marker at byte {pos}, found 0x{lead:02x}"
            )));
        }
        let marker_at = pos;
        while bytes.get(pos) == Some(&0xFF) {
            pos += 1;
        }
        let Some(&marker) = bytes.get(pos) else {
            return Err(jpeg_bad(format!(
                "truncated: the file ends inside a marker at byte {pos}"
            )));
        };
        pos += 1;
        match marker {
            0x01 | 0xD0..=0xD7 => continue,
            0x00 | 0xD8 | 0xD9 => {
                return Err(jpeg_bad(format!(
                    "corrupt: unexpected marker 0xFF{marker:02X} at byte {marker_at} before the image data"
                )))
            }
            _ => {}
        }
        let Some(len) = be_u16(bytes, pos) else {
            return Err(jpeg_bad(format!(
                "truncated: the file ends in the length of marker 0xFF{marker:02X} at byte {marker_at}"
            )));
        };
        if len < 2 {
            return Err(jpeg_bad(format!(
                "corrupt: marker 0xFF{marker:02X} at byte {marker_at} has length {len} (< 2)"
            )));
        }
        let end = pos + usize::from(len);
        let Some(segment) = bytes.get(pos + 2..end) else {
            return Err(jpeg_bad(format!(
                "truncated: marker 0xFF{marker:02X} at byte {marker_at} claims {len} bytes, the file ends at byte {}",
                bytes.len()
            )));
        };
        match marker {
            0xC0..=0xC3 | 0xC5..=0xC7 | 0xC9..=0xCB | 0xCD..=0xCF if frame.is_none() => {
                let (Some(h), Some(w)) = (be_u16(segment, 1), be_u16(segment, 3)) else {
                    return Err(jpeg_bad(format!(
                        "corrupt: frame header (SOF) at byte {marker_at} is {} bytes, too short",
                        segment.len()
                    )));
                };
                frame = Some((marker, w, h));
            }
            0xE1 if exif.is_none() && segment.starts_with(EXIF_APP1_PREFIX) => {
                exif = segment.get(EXIF_APP1_PREFIX.len()..);
            }
            0xE1 if xmp.is_none() && segment.starts_with(XMP_APP1_PREFIX) => {
                xmp = segment.get(XMP_APP1_PREFIX.len()..);
            }
            0xDA => sos_offset = Some(marker_at),
            _ => {}
        }
        pos = end;
    }
    let Some((sof_marker, width, height)) = frame else {
        return Err(jpeg_bad("corrupt: no frame header (SOF) before the image data"));
    };
    if height == 0 {
        return Err(Error::unsupported(
            "JPEG header",
            "the frame header gives height 0 (height defined later by a DNL marker)",
        ));
    }
    if width == 0 {
        return Err(jpeg_bad("corrupt: the frame header gives width 0"));
    }
    Ok(Container {
        format: ImageFormat::Jpeg,
        width: u32::from(width),
        height: u32::from(height),
        exif,
        xmp,
        jpeg: sos_offset.map(|sos_offset| JpegFrame { sof_marker, sos_offset }),
        notes: Vec::new(),
    })
}

/// Names JPEG coding processes the decoder (zune-jpeg) cannot decode, by SOF
/// marker; `None` for baseline, extended-sequential and progressive Huffman.
fn unsupported_jpeg_process(sof_marker: u8) -> Option<&'static str> {
    match sof_marker {
        0xC0..=0xC2 => None,
        0xC3 => Some("lossless Huffman (SOF3)"),
        0xC5..=0xC7 => Some("hierarchical Huffman (SOF5-7)"),
        0xC9 => Some("extended sequential arithmetic (SOF9)"),
        0xCA => Some("progressive arithmetic (SOF10)"),
        0xCB => Some("lossless arithmetic (SOF11)"),
        _ => Some("hierarchical arithmetic (SOF13-15)"),
    }
}

/// How the entropy-coded data of a JPEG ends ([`jpeg_scan_end`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ScanEnd {
    /// An end-of-image (EOI) marker is reached.
    Eoi,
    /// The input ends first: the file is truncated.
    Truncated,
    /// Bytes that cannot occur there in a JPEG, at this offset: the file is
    /// corrupt (not merely cut short).
    Corrupt { at: usize, what: &'static str },
}

/// How the entropy-coded data from the SOS at `sos` ends: at an EOI marker,
/// at the end of the input (truncated), or at bytes no JPEG has there
/// (corrupt: a reserved marker code, or a marker segment not followed by a
/// marker). Linear in the bytes scanned; skips marker segments between
/// progressive scans by their length.
fn jpeg_scan_end(bytes: &[u8], sos: usize) -> ScanEnd {
    let mut pos = sos;
    loop {
        while bytes.get(pos) == Some(&0xFF) {
            pos += 1;
        }
        let Some(&marker) = bytes.get(pos) else {
            return ScanEnd::Truncated;
        };
        let marker_at = pos.saturating_sub(1);
        pos += 1;
        match marker {
            0xD9 => return ScanEnd::Eoi,
            0x01 | 0xD0..=0xD7 => continue,
            // 0x00 is stuffing (only inside scan data), 0x02..=0xBF are reserved
            // codes, 0xD8 is a second start of image.
            0x00 | 0x02..=0xBF | 0xD8 => {
                return ScanEnd::Corrupt { at: marker_at, what: "an invalid JPEG marker code" }
            }
            _ => {}
        }
        let Some(len) = be_u16(bytes, pos) else {
            return ScanEnd::Truncated;
        };
        pos += usize::from(len);
        if marker != 0xDA {
            match bytes.get(pos) {
                None => return ScanEnd::Truncated,
                Some(0xFF) => continue,
                Some(_) => {
                    return ScanEnd::Corrupt {
                        at: pos,
                        what: "a marker segment not followed by a marker",
                    }
                }
            }
        }
        loop {
            let Some(rest) = bytes.get(pos..) else {
                return ScanEnd::Truncated;
            };
            let Some(off) = rest.iter().position(|&b| b == 0xFF) else {
                return ScanEnd::Truncated;
            };
            pos += off;
            match bytes.get(pos + 1) {
                None => return ScanEnd::Truncated,
                Some(0x00 | 0xD0..=0xD7) => pos += 2,
                Some(_) => break,
            }
        }
    }
}

fn png_bad(reason: impl Into<String>) -> Error {
    Error::bad_input("PNG header", reason)
}

/// Walks the PNG chunks, collecting IHDR, the first eXIf and the first
/// uncompressed XMP iTXt. Chunk CRCs are left to the decoder.
fn scan_png(bytes: &[u8]) -> Result<Container<'_>> {
    let mut pos = PNG_SIGNATURE.len();
    let mut dims = None;
    let mut exif = None;
    let mut xmp = None;
    let mut notes = Vec::new();
    while let (Some(len), Some(kind)) = (be_u32(bytes, pos), bytes.get(pos + 4..pos + 8)) {
        let data_start = pos + 8;
        let data = usize::try_from(len)
            .ok()
            .and_then(|l| bytes.get(data_start..data_start.checked_add(l)?));
        let first = dims.is_none();
        if first && kind != b"IHDR" {
            return Err(png_bad(format!(
                "corrupt: the first chunk is {:?}, not IHDR",
                String::from_utf8_lossy(kind)
            )));
        }
        let Some(data) = data else {
            if first {
                return Err(png_bad("truncated: the file ends inside the IHDR chunk"));
            }
            notes.push(format!(
                "PNG chunk {:?} at byte {pos} runs past the end of the file",
                String::from_utf8_lossy(kind)
            ));
            break;
        };
        match kind {
            b"IHDR" if first => {
                let (Some(w), Some(h)) = (be_u32(data, 0), be_u32(data, 4)) else {
                    return Err(png_bad(format!("corrupt: IHDR is {} bytes, not 13", data.len())));
                };
                if w == 0 || h == 0 {
                    return Err(png_bad(format!("corrupt: IHDR gives a {w} x {h} image")));
                }
                dims = Some((w, h));
            }
            b"eXIf" if exif.is_none() => exif = Some(data),
            b"iTXt" if xmp.is_none() => {
                if let Some(text) = png_xmp_itxt(data, &mut notes) {
                    xmp = Some(text);
                }
            }
            b"acTL" => notes.push("animated PNG: only the default image is used".into()),
            b"IEND" => break,
            _ => {}
        }
        pos = data_start + data.len() + 4;
    }
    let Some((width, height)) = dims else {
        return Err(png_bad("truncated: the file ends before the IHDR chunk"));
    };
    Ok(Container { format: ImageFormat::Png, width, height, exif, xmp, jpeg: None, notes })
}

/// The text of an iTXt chunk whose keyword is `XML:com.adobe.xmp`, when
/// uncompressed.
fn png_xmp_itxt<'a>(data: &'a [u8], notes: &mut Vec<String>) -> Option<&'a [u8]> {
    let rest = data.strip_prefix(XMP_PNG_KEYWORD)?.strip_prefix(b"\0")?;
    let (&compressed, rest) = rest.split_first()?;
    let rest = rest.get(1..)?;
    let language_end = rest.iter().position(|&b| b == 0)?;
    let rest = rest.get(language_end + 1..)?;
    let translated_end = rest.iter().position(|&b| b == 0)?;
    let text = rest.get(translated_end + 1..)?;
    if compressed != 0 {
        notes.push("PNG XMP is zlib-compressed; compressed XMP is not read".into());
        return None;
    }
    Some(text)
}

fn check_size(limits: &Limits, width: u32, height: u32) -> Result<()> {
    if width > limits.max_dimension {
        return Err(Error::limit("photo width", limits.max_dimension.into(), width.into()));
    }
    if height > limits.max_dimension {
        return Err(Error::limit("photo height", limits.max_dimension.into(), height.into()));
    }
    let pixels = u64::from(width) * u64::from(height);
    if pixels > limits.max_pixels {
        return Err(Error::limit("photo pixels", limits.max_pixels, pixels));
    }
    Ok(())
}

fn scan<'a>(bytes: &'a [u8], limits: &Limits) -> Result<Container<'a>> {
    let got = u64::try_from(bytes.len()).unwrap_or(u64::MAX);
    if got > limits.max_bytes {
        return Err(Error::limit("photo bytes", limits.max_bytes, got));
    }
    let container = match sniff_format(bytes)? {
        ImageFormat::Jpeg => scan_jpeg(bytes)?,
        ImageFormat::Png => scan_png(bytes)?,
    };
    check_size(limits, container.width, container.height)?;
    Ok(container)
}

/// Reads a photo's header dimensions, EXIF and XMP without decoding pixels.
///
/// Enforces `max_bytes`, then `max_dimension` and `max_pixels` on the header's
/// size, before anything else. Errors: [`Error::LimitExceeded`] ("photo bytes",
/// "photo width", "photo height", "photo pixels"), [`Error::BadInput`] for a
/// non-image or a corrupt/truncated header, [`Error::Unsupported`] for a JPEG
/// whose height is deferred to a DNL marker. Corrupt metadata is never an
/// error (see [`PhotoMetadata::notes`]).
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

fn parse_exif(block: &[u8], notes: &mut Vec<String>) -> Option<exif::Exif> {
    if block.len() > MAX_EXIF_BYTES {
        notes.push(format!(
            "EXIF block of {} bytes is over the {MAX_EXIF_BYTES}-byte limit and was ignored",
            block.len()
        ));
        return None;
    }
    let mut reader = exif::Reader::new();
    reader.continue_on_error(true);
    match reader.read_raw(block.to_vec()) {
        Ok(e) => Some(e),
        Err(exif::Error::PartialResult(partial)) => {
            let (e, errors) = partial.into_inner();
            for err in errors {
                notes.push(format!("EXIF partly unreadable: {err}"));
            }
            Some(e)
        }
        Err(err) => {
            notes.push(format!("EXIF unreadable, ignored: {err}"));
            None
        }
    }
}

#[derive(Debug)]
struct ExifTags {
    orientation: u16,
    gps: Option<GpsFix>,
    focal_length_mm: Option<f64>,
    focal_35mm_mm: Option<f64>,
    make: Option<String>,
    model: Option<String>,
    datetime_original: Option<String>,
}

impl Default for ExifTags {
    fn default() -> Self {
        ExifTags {
            orientation: 1,
            gps: None,
            focal_length_mm: None,
            focal_35mm_mm: None,
            make: None,
            model: None,
            datetime_original: None,
        }
    }
}

fn exif_tags(e: &exif::Exif, notes: &mut Vec<String>) -> ExifTags {
    use exif::{In, Tag, Value};
    let field = |tag: Tag| e.get_field(tag, In::PRIMARY).map(|f| &f.value);
    let text = |tag: Tag| match field(tag) {
        Some(Value::Ascii(parts)) => parts.first().and_then(|p| exif_text(p)),
        _ => None,
    };
    let first_rational = |tag: Tag| match field(tag) {
        Some(Value::Rational(r)) => r.first().and_then(|r| rational(r.num, r.denom)),
        _ => None,
    };
    let orientation = match field(Tag::Orientation).and_then(|v| v.get_uint(0)) {
        None => 1,
        Some(o @ 1..=8) => o as u16,
        Some(o) => {
            notes.push(format!("EXIF Orientation {o} is not in 1..=8; treated as 1"));
            1
        }
    };
    let focal = |v: Option<f64>, name: &str, notes: &mut Vec<String>| match v {
        Some(f) if f > 0.0 && f <= MAX_FOCAL_LENGTH_MM => Some(f),
        Some(f) => {
            if f != 0.0 {
                notes.push(format!("EXIF {name} {f} mm is out of range; ignored"));
            }
            None
        }
        None => None,
    };
    let focal_length_mm = focal(first_rational(Tag::FocalLength), "FocalLength", notes);
    let focal_35mm_mm = focal(
        field(Tag::FocalLengthIn35mmFilm).and_then(|v| v.get_uint(0)).map(f64::from),
        "FocalLengthIn35mmFilm",
        notes,
    );
    let gps = gps_fix(e, notes);
    ExifTags {
        orientation,
        gps,
        focal_length_mm,
        focal_35mm_mm,
        make: text(Tag::Make),
        model: text(Tag::Model),
        datetime_original: text(Tag::DateTimeOriginal),
    }
}

fn exif_text(raw: &[u8]) -> Option<String> {
    let raw = raw.get(..MAX_EXIF_TEXT_BYTES).unwrap_or(raw);
    let s = String::from_utf8_lossy(raw);
    let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    (!s.is_empty()).then(|| s.to_string())
}

/// `num / denom`, `None` for a zero denominator.
fn rational(num: u32, denom: u32) -> Option<f64> {
    (denom != 0).then(|| f64::from(num) / f64::from(denom))
}

/// One signed coordinate from EXIF degrees/minutes/seconds rationals
/// `(num, denom)` and a hemisphere reference, and a note when it is not in
/// the standard form. Minutes and seconds must lie in [0, 60); the result
/// must not exceed `max_deg` in magnitude. `Err` says why the value was
/// refused.
///
/// EXIF requires three rationals (degrees, minutes, seconds). Fewer are read
/// with the missing ones as 0 only when the last one given has a fraction
/// (`4684260/100000` alone is 46.8426°, decimal degrees as some writers store
/// them): its unit is certain and its precision is stated by the writer, so
/// the value is kept, with a note that says how it was read. When the last
/// one given is whole (`46/1` alone, or `46/1, 50/1`) the record cannot be
/// told from one whose minutes or seconds were dropped, and the position
/// could be up to 1° (111 km) or 1′ (1.85 km) off — far outside any photo's
/// footprint — so it is refused rather than reported as a fix.
fn dms_coordinate(
    dms: &[(u32, u32)],
    hemisphere: Option<u8>,
    positive: u8,
    negative: u8,
    max_deg: f64,
) -> std::result::Result<(f64, Option<String>), String> {
    if dms.is_empty() || dms.len() > 3 {
        return Err(format!("has {} components, not 1 to 3", dms.len()));
    }
    let note = match dms {
        [.., (num, denom)] if dms.len() < 3 => {
            let unit = if dms.len() == 1 { "degrees" } else { "minutes" };
            if *denom != 0 && num % denom == 0 {
                return Err(format!(
                    "has {} of the 3 rationals (degrees, minutes, seconds) and whole {unit}: \
                     the rest may have been dropped, up to 1 {} off",
                    dms.len(),
                    if dms.len() == 1 { "degree (111 km)" } else { "minute (1.85 km)" }
                ));
            }
            Some(format!(
                "has {} of the 3 rationals (degrees, minutes, seconds); read as decimal {unit}",
                dms.len()
            ))
        }
        _ => None,
    };
    let mut parts = [0.0f64; 3];
    for (slot, &(num, denom)) in parts.iter_mut().zip(dms) {
        *slot =
            rational(num, denom).ok_or_else(|| format!("{num}/{denom} has a zero denominator"))?;
    }
    let [deg, min, sec] = parts;
    if !(0.0..60.0).contains(&min) || !(0.0..60.0).contains(&sec) {
        return Err(format!("minutes {min} or seconds {sec} are not in [0, 60)"));
    }
    let value = deg + min / 60.0 + sec / 3600.0;
    if value > max_deg {
        return Err(format!("{value} degrees is more than {max_deg}"));
    }
    match hemisphere.map(|h| h.to_ascii_uppercase()) {
        Some(h) if h == positive => Ok((value, note)),
        Some(h) if h == negative => Ok((-value, note)),
        Some(h) => Err(format!(
            "reference {:?} is not {} or {}",
            h as char, positive as char, negative as char
        )),
        None => Err("has no hemisphere reference".into()),
    }
}

fn gps_fix(e: &exif::Exif, notes: &mut Vec<String>) -> Option<GpsFix> {
    use exif::{In, Tag, Value};
    let field = |tag: Tag| e.get_field(tag, In::PRIMARY).map(|f| &f.value);
    let rationals = |tag: Tag| match field(tag) {
        Some(Value::Rational(r)) => Some(r.iter().map(|r| (r.num, r.denom)).collect::<Vec<_>>()),
        _ => None,
    };
    let reference = |tag: Tag| match field(tag) {
        Some(Value::Ascii(parts)) => parts.first().and_then(|p| p.first().copied()),
        _ => None,
    };
    let (lat, lon) = match (rationals(Tag::GPSLatitude), rationals(Tag::GPSLongitude)) {
        (None, None) => return None,
        (Some(lat), Some(lon)) => (lat, lon),
        _ => {
            notes.push("EXIF GPS has only one of latitude and longitude; ignored".into());
            return None;
        }
    };
    if let Some(b'V' | b'v') = reference(Tag::GPSStatus) {
        notes.push("EXIF GPSStatus is V (measurement void); GPS ignored".into());
        return None;
    }
    let (lat, lat_note) = dms_coordinate(&lat, reference(Tag::GPSLatitudeRef), b'N', b'S', 90.0)
        .map_err(|why| notes.push(format!("EXIF GPSLatitude {why}; GPS ignored")))
        .ok()?;
    let (lon, lon_note) = dms_coordinate(&lon, reference(Tag::GPSLongitudeRef), b'E', b'W', 180.0)
        .map_err(|why| notes.push(format!("EXIF GPSLongitude {why}; GPS ignored")))
        .ok()?;
    notes.extend(lat_note.map(|n| format!("EXIF GPSLatitude {n}")));
    notes.extend(lon_note.map(|n| format!("EXIF GPSLongitude {n}")));
    if lat == 0.0 && lon == 0.0 {
        notes.push("EXIF GPS is exactly 0, 0 (the usual 'no fix' placeholder); ignored".into());
        return None;
    }
    let altitude_m = match rationals(Tag::GPSAltitude).as_deref() {
        None | Some([]) => None,
        Some(&[(num, denom), ..]) => {
            let sign = match field(Tag::GPSAltitudeRef).and_then(|v| v.get_uint(0)) {
                None | Some(0) => Some(1.0),
                Some(1) => Some(-1.0),
                Some(r) => {
                    notes.push(format!("EXIF GPSAltitudeRef {r} is not 0 or 1; altitude ignored"));
                    None
                }
            };
            match (sign, rational(num, denom)) {
                (Some(s), Some(a)) if a <= MAX_ABS_ALTITUDE_M => Some(s * a),
                (Some(_), _) => {
                    notes.push(format!("EXIF GPSAltitude {num}/{denom} is invalid; ignored"));
                    None
                }
                (None, _) => None,
            }
        }
    };
    Some(GpsFix { lat_deg: lat, lon_deg: lon, altitude_m })
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    let (&first, rest) = needle.split_first()?;
    let mut from = 0;
    while let Some(off) = haystack.get(from..)?.iter().position(|&b| b == first) {
        let at = from + off;
        if haystack.get(at + 1..at + needle.len()) == Some(rest) {
            return Some(at);
        }
        from = at + 1;
    }
    None
}

/// The DJI flight record in an XMP packet: the text between `<x:xmpmeta` and
/// `</x:xmpmeta>` (or the whole packet when those are missing), searched for
/// `drone-dji:` values in attribute form (`drone-dji:RelativeAltitude="+40.10"`)
/// and element form (`<drone-dji:GimbalYawDegree>-132.3</drone-dji:GimbalYawDegree>`).
/// Values are decimal numbers with optional sign and surrounding whitespace;
/// non-finite or out-of-range values count as absent. `None` when no value is
/// found. Work is linear in the packet length.
pub fn parse_dji_xmp(xmp: &[u8]) -> Option<DjiXmp> {
    let xmp = xmp.get(..MAX_XMP_BYTES).unwrap_or(xmp);
    let body = match find(xmp, b"<x:xmpmeta") {
        Some(start) => {
            let tail = xmp.get(start..).unwrap_or_default();
            match find(tail, b"</x:xmpmeta>") {
                Some(end) => tail.get(..end).unwrap_or(tail),
                None => tail,
            }
        }
        None => xmp,
    };
    let angle = |name: &str| dji_value(body, name, MAX_ABS_ANGLE_DEG);
    let altitude = |name: &str| dji_value(body, name, MAX_ABS_ALTITUDE_M);
    let dji = DjiXmp {
        relative_altitude_m: altitude("RelativeAltitude"),
        absolute_altitude_m: altitude("AbsoluteAltitude"),
        gimbal_yaw_deg: angle("GimbalYawDegree"),
        gimbal_pitch_deg: angle("GimbalPitchDegree"),
        gimbal_roll_deg: angle("GimbalRollDegree"),
        flight_yaw_deg: angle("FlightYawDegree"),
        flight_pitch_deg: angle("FlightPitchDegree"),
        flight_roll_deg: angle("FlightRollDegree"),
        dewarp_data: dewarp_data(body),
        dewarp_flag: dji_value(body, "DewarpFlag", 1.0).filter(|f| *f == 0.0 || *f == 1.0),
    };
    (dji != DjiXmp::default()).then_some(dji)
}

fn dji_value(body: &[u8], name: &str, max_abs: f64) -> Option<f64> {
    first_dji_property(body, name, MAX_XMP_VALUE_BYTES, |text| {
        parse_signed_decimal(text).filter(|v| v.abs() <= max_abs)
    })
}

/// The `DewarpData` calibration (see [`DjiXmp::dewarp_data`]): the first
/// value of that name that is an optional `date;` and nine comma-separated
/// decimals with positive focal lengths.
fn dewarp_data(body: &[u8]) -> Option<[f64; 9]> {
    first_dji_property(body, "DewarpData", MAX_XMP_DEWARP_BYTES, |text| {
        let numbers = text.rsplit(|&b| b == b';').next().unwrap_or(text);
        let parsed: Vec<f64> =
            numbers.split(|&b| b == b',').map(parse_signed_decimal).collect::<Option<_>>()?;
        let v: [f64; 9] = parsed.try_into().ok()?;
        (v[0] > 0.0 && v[1] > 0.0).then_some(v)
    })
}

/// The first `drone-dji:{name}` property (attribute or element, preceded by
/// `<` or whitespace) whose value text, at most `max_bytes` long, `parse`
/// accepts.
fn first_dji_property<T>(
    body: &[u8],
    name: &str,
    max_bytes: usize,
    parse: impl Fn(&[u8]) -> Option<T>,
) -> Option<T> {
    let needle = format!("drone-dji:{name}");
    let needle = needle.as_bytes();
    let mut from = 0;
    while let Some(off) = body.get(from..).and_then(|b| find(b, needle)) {
        let at = from + off;
        from = at + needle.len();
        let before = at.checked_sub(1).and_then(|i| body.get(i)).copied();
        if !matches!(before, Some(b'<') | Some(b' ' | b'\t' | b'\r' | b'\n')) {
            continue;
        }
        if let Some(v) =
            text_after_name(body.get(from..).unwrap_or_default(), max_bytes).and_then(&parse)
        {
            return Some(v);
        }
    }
    None
}

/// The text of a value after a property name: `="v"`, `='v'` or `>v<`,
/// each with optional whitespace, at most `max_bytes` long.
fn text_after_name(rest: &[u8], max_bytes: usize) -> Option<&[u8]> {
    let (&first, after) = rest.split_first()?;
    let (raw, terminator) = if first == b'>' {
        (after, b'<')
    } else {
        let rest = rest.trim_ascii_start().strip_prefix(b"=")?.trim_ascii_start();
        let (&quote, rest) = rest.split_first()?;
        if quote != b'"' && quote != b'\'' {
            return None;
        }
        (rest, quote)
    };
    let window = raw.get(..max_bytes + 1).unwrap_or(raw);
    let end = window.iter().position(|&b| b == terminator)?;
    window.get(..end)
}

/// A decimal number with optional surrounding whitespace and one optional
/// leading `+` or `-` (exponents allowed); `None` for anything else,
/// including `inf` and `NaN`.
fn parse_signed_decimal(text: &[u8]) -> Option<f64> {
    let text = text.trim_ascii();
    let unsigned = text.strip_prefix(b"+").or_else(|| text.strip_prefix(b"-")).unwrap_or(text);
    if !unsigned.first()?.is_ascii_digit() && unsigned.first() != Some(&b'.') {
        return None;
    }
    let v: f64 = std::str::from_utf8(text).ok()?.parse().ok()?;
    v.is_finite().then_some(v)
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
    fn sniffs_magic_bytes_and_names_what_else_was_seen() {
        assert_eq!(sniff_format(b"\x89PNG\r\n\x1a\nrest").unwrap(), ImageFormat::Png);
        assert_eq!(sniff_format(b"\xff\xd8\xff\xe0").unwrap(), ImageFormat::Jpeg);
        let msg = |b: &[u8]| sniff_format(b).unwrap_err().to_string();
        assert!(msg(b"").contains("empty"), "{}", msg(b""));
        assert!(msg(b"lat,lon\n1,2\n").contains("looks like text"));
        assert!(msg(b"GIF89a....").contains("GIF"));
        let cut_utf8 = format!("{}é and more", "a".repeat(511));
        assert!(msg(cut_utf8.as_bytes()).contains("looks like text"));
        assert!(msg(b"abc\x01\x02def").contains("binary data"));
        assert!(msg(b"\x89PN").contains("truncated image signature"));
        let binary = msg(&[0u8, 1, 2, 250, 251, 9]);
        assert!(binary.contains("unrecognised binary data (6 bytes"), "{binary}");
        assert!(!binary.contains("fa fb"), "the bytes are not echoed: {binary}");
        assert!(msg(b"").starts_with("bad input: photo: not a JPEG or PNG image"));
    }

    #[test]
    fn dms_closed_form_and_hemispheres() {
        let v = dms_coordinate(&[(46, 1), (50, 1), (3375, 100)], Some(b'N'), b'N', b'S', 90.0);
        let (v, note) = v.unwrap();
        assert!((v - (46.0 + 50.0 / 60.0 + 33.75 / 3600.0)).abs() < 1e-12 && note.is_none());
        let v = dms_coordinate(&[(91, 1), (59, 1), (0, 1)], Some(b'W'), b'E', b'W', 180.0);
        assert!((v.unwrap().0 + (91.0 + 59.0 / 60.0)).abs() < 1e-12);
        let v = dms_coordinate(&[(4_684_260, 100_000)], Some(b's'), b'N', b'S', 90.0);
        let (v, note) = v.unwrap();
        assert!((v + 46.8426).abs() < 1e-12);
        assert!(note.unwrap().contains("read as decimal degrees"));
        let v = dms_coordinate(&[(46, 1), (5055, 100)], Some(b'N'), b'N', b'S', 90.0);
        let (v, note) = v.unwrap();
        assert!((v - (46.0 + 50.55 / 60.0)).abs() < 1e-12);
        assert!(note.unwrap().contains("read as decimal minutes"));
    }

    #[test]
    fn dms_refuses_bad_values() {
        let bad = |dms: &[(u32, u32)], h: Option<u8>| {
            dms_coordinate(dms, h, b'N', b'S', 90.0).unwrap_err()
        };
        assert!(bad(&[(46, 0), (0, 1), (0, 1)], Some(b'N')).contains("zero denominator"));
        assert!(bad(&[(91, 1), (0, 1), (0, 1)], Some(b'N')).contains("more than 90"));
        assert!(bad(&[(90, 1), (0, 1), (1, 1)], Some(b'N')).contains("more than 90"));
        assert!(bad(&[(46, 1), (60, 1), (0, 1)], Some(b'N')).contains("[0, 60)"));
        assert!(bad(&[(46, 1), (0, 1), (0, 1)], Some(b'E')).contains("not N or S"));
        assert!(bad(&[(46, 1), (0, 1), (0, 1)], None).contains("no hemisphere"));
        assert!(bad(&[], Some(b'N')).contains("components"));
        assert!(bad(&[(46, 1)], Some(b'N')).contains("whole degrees"));
        assert!(bad(&[(4_600_000, 100_000)], Some(b'N')).contains("111 km"));
        assert!(bad(&[(46, 1), (50, 1)], Some(b'N')).contains("whole minutes"));
    }

    #[test]
    fn dji_xmp_attribute_and_element_forms() {
        let xmp = br#"<?xpacket?><x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:Description
            drone-dji:RelativeAltitude="+40.10" drone-dji:AbsoluteAltitude = '-12.5'
            drone-dji:GimbalRollDegree="+0.00">
            <drone-dji:GimbalYawDegree> -132.3 </drone-dji:GimbalYawDegree>
            <drone-dji:FlightYawDegree>+7</drone-dji:FlightYawDegree>
            </rdf:Description></x:xmpmeta>"#;
        let d = parse_dji_xmp(xmp).unwrap();
        assert_eq!(d.relative_altitude_m, Some(40.10));
        assert_eq!(d.absolute_altitude_m, Some(-12.5));
        assert_eq!(d.gimbal_roll_deg, Some(0.0));
        assert_eq!(d.gimbal_yaw_deg, Some(-132.3));
        assert_eq!(d.flight_yaw_deg, Some(7.0));
        assert_eq!(d.gimbal_pitch_deg, None);
    }

    #[test]
    fn dji_xmp_refuses_garbage_and_out_of_range() {
        let xmp = br#"<x:xmpmeta> drone-dji:GimbalYawDegree="NaN" drone-dji:GimbalPitchDegree="inf"
            drone-dji:GimbalRollDegree="720" drone-dji:FlightYawDegree="++1"
            drone-dji:FlightRollDegree="12abc" drone-dji:RelativeAltitudeX="5"
            xdrone-dji:AbsoluteAltitude="5" </x:xmpmeta>"#;
        assert_eq!(parse_dji_xmp(xmp), None);
        assert_eq!(parse_dji_xmp(b""), None);
        assert_eq!(parse_dji_xmp(b"<drone-dji:FlightPitchDegree>"), None);
    }

    #[test]
    fn dji_dewarp_data_and_flag() {
        // As a Phantom 4 RTK writes them (attribute form, leading space, date prefix).
        let xmp = br#"<x:xmpmeta> drone-dji:DewarpFlag="0"
            drone-dji:DewarpData=" 2018-03-13;3659.780000000000,3653.170000000000,-7.710000000000,45.900000000000,-0.269478000000,0.115681000000,-0.000087561900,-0.000306177000,-0.035762800000"
            </x:xmpmeta>"#;
        let d = parse_dji_xmp(xmp).unwrap();
        let v = d.dewarp_data.unwrap();
        assert_eq!(v[0], 3659.78);
        assert_eq!(v[3], 45.9);
        assert_eq!(v[8], -0.0357628);
        assert_eq!(d.dewarp_flag, Some(0.0));
        // Element form without a date; the K6 variant is a different property.
        let e = b"<drone-dji:DewarpDataK6>1,2,3</drone-dji:DewarpDataK6><drone-dji:DewarpData>3000,3000,0,0,-0.1,0,0,0,0</drone-dji:DewarpData>";
        assert_eq!(parse_dji_xmp(e).unwrap().dewarp_data.unwrap()[4], -0.1);
        // Eight numbers, a zero focal length, garbage or a flag of 2 are absent.
        for bad in [
            &br#"drone-dji:DewarpData="2020;1,1,0,0,0,0,0,0""#[..],
            br#"drone-dji:DewarpData="0,1,0,0,0,0,0,0,0""#,
            br#"drone-dji:DewarpData="3000,3000,0,0,x,0,0,0,0""#,
            br#"drone-dji:DewarpFlag="2""#,
        ] {
            let mut xmp = b"<x:xmpmeta> ".to_vec();
            xmp.extend_from_slice(bad);
            assert_eq!(parse_dji_xmp(&xmp), None, "{}", String::from_utf8_lossy(bad));
        }
    }

    #[test]
    fn dji_xmp_later_valid_value_wins_over_earlier_garbage() {
        let xmp = b"<drone-dji:GimbalYawDegree>oops</drone-dji:GimbalYawDegree> drone-dji:GimbalYawDegree=\"45\"";
        assert_eq!(parse_dji_xmp(xmp).unwrap().gimbal_yaw_deg, Some(45.0));
    }

    #[test]
    fn dji_xmp_is_linear_on_hostile_repetition() {
        let mut xmp = b"<x:xmpmeta>".to_vec();
        for _ in 0..30_000 {
            xmp.extend_from_slice(b" drone-dji:GimbalYawDegree=\"");
        }
        assert_eq!(parse_dji_xmp(&xmp), None);
    }

    #[test]
    fn peak_allocation_counts_conversion_and_rotation() {
        assert_eq!(peak_alloc_estimate(10, 30, true, 1, 0), 30);
        assert_eq!(peak_alloc_estimate(10, 80, false, 1, 5), 115);
        assert_eq!(peak_alloc_estimate(10, 30, true, 6, 0), 60);
    }

    #[test]
    fn eoi_scan_skips_stuffing_and_restarts() {
        let sos = [0xFF, 0xDA, 0x00, 0x02];
        let mut data = sos.to_vec();
        data.extend_from_slice(&[0x12, 0xFF, 0x00, 0xFF, 0xD3, 0x34]);
        assert_eq!(jpeg_scan_end(&data, 0), ScanEnd::Truncated);
        data.extend_from_slice(&[0xFF, 0xD9]);
        assert_eq!(jpeg_scan_end(&data, 0), ScanEnd::Eoi);
        let mut progressive = sos.to_vec();
        progressive.extend_from_slice(&[0x55, 0xFF, 0xC4, 0x00, 0x04, 0xFF, 0xD9]);
        progressive.extend_from_slice(&sos);
        assert_eq!(jpeg_scan_end(&progressive, 0), ScanEnd::Truncated, "FF D9 inside a DHT");
        progressive.extend_from_slice(&[0x01, 0xFF, 0xD9]);
        assert_eq!(jpeg_scan_end(&progressive, 0), ScanEnd::Eoi);
    }

    #[test]
    fn a_scan_with_bytes_no_jpeg_has_is_corrupt_not_truncated() {
        let mut data = vec![0xFF, 0xDA, 0x00, 0x02, 0x12, 0xFF, 0x42, 0x00, 0x10];
        data.extend_from_slice(&[0x34; 20]);
        data.extend_from_slice(&[0xFF, 0xD9]);
        assert!(matches!(jpeg_scan_end(&data, 0), ScanEnd::Corrupt { at: 5, .. }));
        // A DHT segment whose length points into the middle of data.
        let dht = [0xFF, 0xDA, 0x00, 0x02, 0x12, 0xFF, 0xC4, 0x00, 0x03, 0x00, 0x77, 0xFF, 0xD9];
        assert!(matches!(jpeg_scan_end(&dht, 0), ScanEnd::Corrupt { at: 10, .. }));
    }

    #[test]
    fn jpeg_process_names() {
        assert_eq!(unsupported_jpeg_process(0xC0), None);
        assert_eq!(unsupported_jpeg_process(0xC2), None);
        assert!(unsupported_jpeg_process(0xCA).unwrap().contains("progressive arithmetic"));
    }
}

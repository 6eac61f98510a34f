//! The container of a photo: its format from the magic bytes, and what a
//! header scan finds (size, EXIF and XMP blocks, the JPEG frame).

use super::jpeg::{scan_jpeg, JpegFrame};
use super::limits::{check_size, Limits};
use super::png::scan_png;
use crate::error::{Error, Result};

pub(super) const PNG_SIGNATURE: &[u8; 8] = b"\x89PNG\r\n\x1a\n";

pub(super) const JPEG_SOI: &[u8; 3] = b"\xff\xd8\xff";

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
    pub(super) fn name(self) -> &'static str {
        match self {
            ImageFormat::Jpeg => "JPEG",
            ImageFormat::Png => "PNG",
        }
    }

    pub(super) fn to_image(self) -> image::ImageFormat {
        match self {
            ImageFormat::Jpeg => image::ImageFormat::Jpeg,
            ImageFormat::Png => image::ImageFormat::Png,
        }
    }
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

#[derive(Debug)]
pub(super) struct Container<'a> {
    pub(super) format: ImageFormat,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) exif: Option<&'a [u8]>,
    pub(super) xmp: Option<&'a [u8]>,
    pub(super) jpeg: Option<JpegFrame>,
    pub(super) notes: Vec<String>,
}

pub(super) fn be_u16(bytes: &[u8], at: usize) -> Option<u16> {
    let b = bytes.get(at..at.checked_add(2)?)?;
    Some(u16::from_be_bytes(b.try_into().ok()?))
}

pub(super) fn be_u32(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at.checked_add(4)?)?;
    Some(u32::from_be_bytes(b.try_into().ok()?))
}

pub(super) fn scan<'a>(bytes: &'a [u8], limits: &Limits) -> Result<Container<'a>> {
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
}

//! JPEG marker segments: the header scan up to the first SOS, the coding
//! processes the decoder cannot decode, and how the compressed data ends.

use super::container::{be_u16, Container, ImageFormat};
use crate::error::{Error, Result};

const EXIF_APP1_PREFIX: &[u8] = b"Exif\0\0";

const XMP_APP1_PREFIX: &[u8] = b"http://ns.adobe.com/xap/1.0/\0";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct JpegFrame {
    pub(super) sof_marker: u8,
    pub(super) sos_offset: usize,
}

fn jpeg_bad(reason: impl Into<String>) -> Error {
    Error::bad_input("JPEG header", reason)
}

/// One JPEG marker segment with a length field.
struct Segment<'a> {
    /// The marker code (the byte after `FF`).
    marker: u8,
    /// Offset of the marker's first `FF`.
    marker_at: usize,
    /// The segment's bytes after its length field.
    payload: &'a [u8],
}

/// Reads the marker at `pos`: the offset after it and, unless it is a
/// standalone marker (TEM, RSTn), its segment.
fn read_segment(bytes: &[u8], mut pos: usize) -> Result<(usize, Option<Segment<'_>>)> {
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
        return Err(jpeg_bad(format!("truncated: the file ends inside a marker at byte {pos}")));
    };
    pos += 1;
    match marker {
        0x01 | 0xD0..=0xD7 => return Ok((pos, None)),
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
    let Some(payload) = bytes.get(pos + 2..end) else {
        return Err(jpeg_bad(format!(
            "truncated: marker 0xFF{marker:02X} at byte {marker_at} claims {len} bytes, the file ends at byte {}",
            bytes.len()
        )));
    };
    Ok((end, Some(Segment { marker, marker_at, payload })))
}

/// Walks the JPEG marker segments from SOI to the first SOS, collecting the
/// frame header, the first EXIF APP1 and the first XMP APP1.
pub(super) fn scan_jpeg(bytes: &[u8]) -> Result<Container<'_>> {
    let mut pos = 2usize;
    let mut frame: Option<(u8, u16, u16)> = None;
    let mut exif = None;
    let mut xmp = None;
    let mut sos_offset = None;
    while sos_offset.is_none() {
        let (next, segment) = read_segment(bytes, pos)?;
        pos = next;
        let Some(Segment { marker, marker_at, payload: segment }) = segment else {
            continue;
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
pub(super) fn unsupported_jpeg_process(sof_marker: u8) -> Option<&'static str> {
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
pub(super) enum ScanEnd {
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
pub(super) fn jpeg_scan_end(bytes: &[u8], sos: usize) -> ScanEnd {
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
#[cfg(test)]
mod tests {
    use super::*;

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

//! PNG chunks: the header scan for IHDR, eXIf and XMP iTXt.

use super::container::{be_u32, Container, ImageFormat, PNG_SIGNATURE};
use crate::error::{Error, Result};

const XMP_PNG_KEYWORD: &[u8] = b"XML:com.adobe.xmp";

fn png_bad(reason: impl Into<String>) -> Error {
    Error::bad_input("PNG header", reason)
}

/// Walks the PNG chunks, collecting IHDR, the first eXIf and the first
/// uncompressed XMP iTXt. Chunk CRCs are left to the decoder.
pub(super) fn scan_png(bytes: &[u8]) -> Result<Container<'_>> {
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

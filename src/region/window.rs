//! A TIFF reference image read by window: the rows a band of tiles needs,
//! decoded from the strips or tiles (a tiled GeoTIFF, a COG) that cover
//! them, through positioned reads of the file. A raster far larger than
//! memory is cut this way with one band of pixels in memory at a time.
//!
//! The pixels are the ones the `image` crate's whole-image decode gives
//! (the same `tiff` decoder reads each chunk), so a bundle cut by window is
//! the bundle cut from the whole image, byte for byte (tested on the Brighton
//! and OrthoLoC GeoTIFFs). Only chunky 8- and 16-bit grey, grey + alpha, RGB
//! and RGBA images are read by window; other layouts are decoded whole
//! ([`Windows::open`] answers `None`).

use std::io::{Read, Seek};

use image::{DynamicImage, ImageBuffer};
use tiff::decoder::{ChunkType, Decoder, DecodingResult};
use tiff::ColorType;

use crate::error::{Error, Result};

/// Largest band decoded at once, pixels (width × rows): the whole-image
/// limit of a decode ([`crate::region::build::MAX_REFERENCE_IMAGE_PIXELS`]).
pub const MAX_WINDOW_PIXELS: u64 = crate::region::build::MAX_REFERENCE_IMAGE_PIXELS;

/// Largest value of one TIFF tag, bytes: the chunk offset and count tables
/// of a 200 000² px raster in 256² tiles (610 000 chunks × 8 bytes) fit.
const MAX_TAG_BYTES: usize = 64 << 20;

/// Largest chunk decoded, bytes (a strip or tile; typical ones are tens of KiB).
const MAX_CHUNK_BYTES: usize = 256 << 20;

/// The chunk layout of the first image of a TIFF.
pub struct Windows<R: Read + Seek> {
    dec: Decoder<R>,
    width: u32,
    height: u32,
    chunk: (u32, u32),
    kind: ChunkType,
    layout: Layout,
    what: String,
}

/// Samples per pixel and their width.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Layout {
    channels: usize,
    wide: bool,
}

impl<R: Read + Seek> Windows<R> {
    /// The first image of the TIFF `reader` (`what` names it in errors),
    /// or `None` for a layout read whole instead (planar, palette, CMYK,
    /// YCbCr kept as such, float or other bit depths).
    ///
    /// # Errors
    /// A file the `tiff` crate cannot parse ([`Error::BadInput`]).
    pub fn open(reader: R, what: &str) -> Result<Option<Windows<R>>> {
        let mut limits = tiff::decoder::Limits::default();
        limits.ifd_value_size = MAX_TAG_BYTES;
        limits.decoding_buffer_size = MAX_CHUNK_BYTES;
        limits.intermediate_buffer_size = MAX_CHUNK_BYTES;
        let bad = |e: tiff::TiffError| Error::bad_input(what, format!("TIFF: {e}"));
        let mut dec = Decoder::new(reader).map_err(bad)?.with_limits(limits);
        let (width, height) = dec.dimensions().map_err(bad)?;
        let planar = dec.find_tag_unsigned::<u16>(tiff::tags::Tag::PlanarConfiguration);
        let chunky = planar.map_err(bad)?.is_none_or(|p| p == 1);
        let layout = match dec.colortype().map_err(bad)? {
            ColorType::Gray(b) => Layout { channels: 1, wide: b == 16 }.with_depth(b),
            ColorType::GrayA(b) => Layout { channels: 2, wide: b == 16 }.with_depth(b),
            ColorType::RGB(b) => Layout { channels: 3, wide: b == 16 }.with_depth(b),
            ColorType::RGBA(b) => Layout { channels: 4, wide: b == 16 }.with_depth(b),
            _ => None,
        };
        let (Some(layout), true) = (layout, chunky) else { return Ok(None) };
        let (kind, chunk) = (dec.get_chunk_type(), dec.chunk_dimensions());
        if chunk.0 == 0 || chunk.1 == 0 {
            return Err(Error::bad_input(what, "TIFF: a chunk of zero size"));
        }
        Ok(Some(Windows { dec, width, height, chunk, kind, layout, what: what.to_owned() }))
    }

    /// The image's `(width, height)`, pixels.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Rows `y0..y1` of the image, whole width, as the whole-image decode
    /// would give them.
    ///
    /// # Errors
    /// A band over [`MAX_WINDOW_PIXELS`] ([`Error::LimitExceeded`]), rows
    /// outside the image or an undecodable chunk ([`Error::BadInput`]).
    pub fn rows(&mut self, y0: u32, y1: u32) -> Result<DynamicImage> {
        if !(y0 < y1 && y1 <= self.height) {
            return Err(Error::bad_input(
                &self.what,
                format!("rows {y0}..{y1} of {}", self.height),
            ));
        }
        let pixels = u64::from(self.width) * u64::from(y1 - y0);
        if pixels > MAX_WINDOW_PIXELS {
            return Err(Error::limit(
                format!("{}: band pixels", self.what),
                MAX_WINDOW_PIXELS,
                pixels,
            ));
        }
        let (cw, ch) = self.chunk;
        let across = match self.kind {
            ChunkType::Strip => 1,
            ChunkType::Tile => self.width.div_ceil(cw),
        };
        let c = self.layout.channels;
        let row_len = self.width as usize * c;
        let len = row_len * (y1 - y0) as usize;
        let mut band =
            if self.layout.wide { Band::U16(vec![0; len]) } else { Band::U8(vec![0; len]) };
        for cy in y0 / ch..y1.div_ceil(ch) {
            for cx in 0..across {
                let index = cy * across + cx;
                let data = self.dec.read_chunk(index).map_err(|e| {
                    Error::bad_input(&self.what, format!("TIFF chunk {index}: {e}"))
                })?;
                // A chunk's data is `dw × dh` pixels (an edge tile's padding is not returned).
                let (dw, dh) = self.dec.chunk_data_dimensions(index);
                let place = Placement {
                    x0: (cx * cw) as usize,
                    top: (cy * ch) as usize,
                    dw: dw as usize,
                    dh: dh as usize,
                    rows: y0 as usize..y1 as usize,
                    row_len,
                    channels: c,
                };
                let ok = match (&mut band, &data) {
                    (Band::U8(b), DecodingResult::U8(d)) => place.copy(b, d),
                    (Band::U16(b), DecodingResult::U16(d)) => place.copy(b, d),
                    _ => false,
                };
                if !ok {
                    return Err(Error::bad_input(
                        &self.what,
                        format!(
                            "TIFF chunk {index}: not the {dw} × {dh} samples its image declares"
                        ),
                    ));
                }
            }
        }
        self.layout.image(self.width, y1 - y0, band, &self.what)
    }
}

/// A band's samples, 8 or 16 bits.
enum Band {
    U8(Vec<u8>),
    U16(Vec<u16>),
}

/// Where a decoded chunk goes in a band.
struct Placement {
    x0: usize,
    top: usize,
    dw: usize,
    dh: usize,
    rows: std::ops::Range<usize>,
    row_len: usize,
    channels: usize,
}

impl Placement {
    /// Copies the chunk rows that fall in the band; `false` when `chunk`
    /// is shorter than its `dw × dh` pixels or does not fit the band.
    fn copy<T: Copy>(&self, band: &mut [T], chunk: &[T]) -> bool {
        let (c, dw) = (self.channels, self.dw);
        if chunk.len() < dw * self.dh * c || self.x0 * c + dw * c > self.row_len {
            return false;
        }
        for r in 0..self.dh {
            let y = self.top + r;
            if !self.rows.contains(&y) {
                continue;
            }
            let at = (y - self.rows.start) * self.row_len + self.x0 * c;
            band[at..at + dw * c].copy_from_slice(&chunk[r * dw * c..(r + 1) * dw * c]);
        }
        true
    }
}

impl Layout {
    /// `self` for 8- and 16-bit samples, `None` for other depths.
    fn with_depth(self, bits: u8) -> Option<Layout> {
        matches!(bits, 8 | 16).then_some(self)
    }

    /// The band's samples as the image the whole decode gives.
    fn image(&self, w: u32, h: u32, band: Band, what: &str) -> Result<DynamicImage> {
        let img = match (self.channels, band) {
            (1, Band::U8(s)) => ImageBuffer::from_raw(w, h, s).map(DynamicImage::ImageLuma8),
            (2, Band::U8(s)) => ImageBuffer::from_raw(w, h, s).map(DynamicImage::ImageLumaA8),
            (3, Band::U8(s)) => ImageBuffer::from_raw(w, h, s).map(DynamicImage::ImageRgb8),
            (4, Band::U8(s)) => ImageBuffer::from_raw(w, h, s).map(DynamicImage::ImageRgba8),
            (1, Band::U16(s)) => ImageBuffer::from_raw(w, h, s).map(DynamicImage::ImageLuma16),
            (2, Band::U16(s)) => ImageBuffer::from_raw(w, h, s).map(DynamicImage::ImageLumaA16),
            (3, Band::U16(s)) => ImageBuffer::from_raw(w, h, s).map(DynamicImage::ImageRgb16),
            (4, Band::U16(s)) => ImageBuffer::from_raw(w, h, s).map(DynamicImage::ImageRgba16),
            _ => None,
        };
        img.ok_or_else(|| Error::internal(what, "band buffer size"))
    }
}

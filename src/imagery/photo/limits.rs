//! Resource limits for one untrusted photo, checked from the container header.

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

pub(super) fn check_size(limits: &Limits, width: u32, height: u32) -> Result<()> {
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

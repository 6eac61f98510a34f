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

mod container;
mod decode;
mod dji_xmp;
mod exif;
mod jpeg;
mod limits;
mod png;

pub use container::{sniff_format, ImageFormat};
pub use decode::{capture_time, decode_photo, read_metadata, Photo, PhotoMetadata};
pub use dji_xmp::{
    parse_dji_xmp, DjiXmp, MAX_ABS_ALTITUDE_M, MAX_ABS_ANGLE_DEG, MAX_XMP_BYTES,
    MAX_XMP_DEWARP_BYTES, MAX_XMP_VALUE_BYTES,
};
pub use exif::{GpsFix, MAX_EXIF_BYTES, MAX_EXIF_TEXT_BYTES, MAX_FOCAL_LENGTH_MM};
pub use limits::{
    Limits, DEFAULT_MAX_ALLOC_BYTES, DEFAULT_MAX_BYTES, DEFAULT_MAX_DIMENSION, DEFAULT_MAX_PIXELS,
    PROGRESSIVE_COEFFICIENT_BYTES_PER_PIXEL,
};

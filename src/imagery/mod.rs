//! The query photo and its camera: untrusted decoding, intrinsics and lens
//! distortion.
//!
//! * [`photo`]: decoding with limits, EXIF orientation, GPS and DJI XMP metadata.
//! * [`camera`]: pinhole intrinsics, from EXIF or a documented default field of view.
//! * [`lens`]: lens distortion (OpenCV's Brown–Conrady model), raw ↔ ideal pixels.

pub mod camera;
pub mod lens;
pub mod photo;

//! Where things are on the Earth: geodetic ↔ projected coordinates and the
//! georeferences that place a reference image on the ground.
//!
//! * [`projection`]: WGS84 ↔ UTM, Web Mercator, and the local east/north frame
//!   every solver works in.
//! * [`georef`]: north-up georeferences of reference images, their file formats
//!   (GeoTIFF tags, world files, JSON sidecars, map indexes) and pixel ↔ world.

pub mod georef;
pub mod projection;

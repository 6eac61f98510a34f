//! A region: reference imagery cut into tiles, described by the network, and
//! stored as a bundle.
//!
//! * [`tiling`]: cutting large orthophotos into overlapping reference tiles.
//! * [`reference`](mod@reference): reference tiles for a bundle — cut, described
//!   by the network, map JPEG.
//! * [`tile_side`]: the tile side chosen from the photos' footprints.
//! * [`window`]: a TIFF reference read by window (strips or tiles), for
//!   rasters larger than memory.
//! * [`build`]: a bundle built from georeferenced imagery (the CLI's and the
//!   page's one code path).
//! * [`bundle`]: the versioned region bundle file (format v2: indexed, read
//!   lazily, checked per block; v1 still opens).

pub mod build;
pub mod bundle;
pub mod reference;
pub mod tile_side;
pub mod tiling;
pub mod window;

//! North-up georeferences of reference tiles, their file formats, pixel ↔ world.
//!
//! # Pixel convention
//!
//! Crate-wide (see the crate docs): continuous `(x, y)` = (column, row) with
//! `(0, 0)` the **centre** of the top-left pixel; the image's top-left corner
//! is `(-0.5, -0.5)` and its bottom-right corner `(w - 0.5, h - 0.5)`.
//! A [`GeoTransform`]'s origin is the CRS position of that top-left *corner*,
//! so pixel `(x, y)` lies at
//! `X = origin_x + (x + 0.5)·pixel_width`, `Y = origin_y − (y + 0.5)·pixel_height`.
//!
//! How each file format's own convention maps onto ours:
//!
//! | source | its convention | ours |
//! |---|---|---|
//! | GeoTIFF, `RasterType` PixelIsArea (default) | raster (0, 0) = top-left corner of pixel (0, 0) | x = raster − 0.5 |
//! | GeoTIFF, PixelIsPoint | raster (0, 0) = centre of pixel (0, 0) | x = raster (origin shifted by half a pixel, as GDAL does) |
//! | world file (`.pgw/.jgw/.tfw/.wld`) | lines 5–6 = centre of the top-left pixel | origin = that − half a pixel |
//! | skyloc sidecar JSON | `origin_x/y` = top-left corner of the top-left pixel | same as [`GeoTransform`] |
//! | Brighton `orthophoto_georef.json` | `top_left_corner_of_top_left_pixel_*` | same |
//! | Brighton `ground_truth.csv` `ortho_px_x/y` | (0, 0) = top-left corner | x = ortho_px_x − 0.5 |
//! | wildnav `map.csv`, aero-vloc `map_metadata.txt` | outer corner lat/lon; `lat = tl + row/h·(br − tl)` with row 0 at the top edge | x = their col − 0.5; the transform is that same linear interpolation in degrees |
//! | OrthoLoC DOP GeoTIFF | PixelIsArea, `X = X0 + col·s` with col 0 at the left edge | x = col − 0.5 |
//!
//! The skyloc sidecar JSON schema is described at [`parse_sidecar`].

mod crs;
mod discovery;
mod file_set;
mod geotiff;
mod index;
mod sidecar;
mod tile;
mod world_file;

pub use crs::Crs;
pub use discovery::{discover_region, DiscoveredRegion, RegionOptions};
#[cfg(not(target_arch = "wasm32"))]
pub use discovery::{load_region_folder, load_region_folder_with, RegionFolder};
#[cfg(not(target_arch = "wasm32"))]
pub use file_set::DiskFolder;
pub use file_set::{is_plain_relative, read_all, read_text, FileReader, FileSet, MemoryFiles};
pub use geotiff::{
    geotiff_nodata, geotiff_nodata_reader, parse_geotiff, parse_geotiff_with, tiff_has_mask_image,
    tiff_has_mask_image_reader, GeoTiffGeoref, NoDataValue, RasterType, LOSSY_TIFF_COMPRESSIONS,
    MASK_TO_ALPHA_HINT, MAX_TIFF_IMAGES_SCANNED, TIFF_SUBFILE_MASK,
};
pub use index::{
    parse_map_csv, parse_map_csv_index, parse_map_metadata_txt, tile_from_corners, TileIndex,
    INDEX_FILE_NAMES,
};
pub use sidecar::{parse_sidecar, parse_sidecar_json, Sidecar};
pub use tile::{GeoTransform, TileGeoref, NORTH_UP_ROTATION_TOLERANCE, SAME_GEOREF_TOLERANCE};
pub use world_file::{parse_prj, parse_world_file};

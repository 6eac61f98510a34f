//! Discovery of the georeferenced images of a folder or of any [`FileSet`].

use std::path::Path;
#[cfg(not(target_arch = "wasm32"))]
use std::path::PathBuf;

use super::crs::Crs;
use super::file_set::{read_text as read_set_text, FileReader, FileSet};
use super::geotiff::{parse_geotiff_reader, MASK_TO_ALPHA_HINT};
use super::index::{parse_map_csv_index, parse_map_metadata_txt, INDEX_FILE_NAMES};
use super::sidecar::{parse_sidecar, Sidecar};
use super::tile::TileGeoref;
use super::world_file::{parse_prj, parse_world_file};
use crate::error::{Error, Result, ResultExt};

/// Options for [`discover_region`] and [`load_region_folder_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RegionOptions {
    /// CRS that replaces GeoTIFF GeoKeys and supplies the CRS of world files
    /// without a `.prj` (e.g. `Some(Crs::LocalMetric)` for OrthoLoC).
    pub crs_override: Option<Crs>,
}

/// What [`discover_region`] found in a [`FileSet`].
#[derive(Clone, Debug, PartialEq)]
pub struct DiscoveredRegion {
    /// Georeferenced images by file name: in index order when an index file
    /// was used, otherwise sorted by name.
    pub tiles: Vec<(String, TileGeoref)>,
    /// Files that were not used, each with the reason (missing from an
    /// index, an image without a georeference, a GeoTIFF duplicated by a PNG).
    pub skipped: Vec<(String, String)>,
}

/// What [`load_region_folder_with`] found.
#[cfg(not(target_arch = "wasm32"))]
#[derive(Clone, Debug, PartialEq)]
pub struct RegionFolder {
    /// Georeferenced images: in index order when an index file was used,
    /// otherwise sorted by path.
    pub tiles: Vec<(PathBuf, TileGeoref)>,
    /// Files that were not used, each with the reason (missing from an
    /// index, an image without a georeference, a GeoTIFF duplicated by a PNG).
    pub skipped: Vec<(PathBuf, String)>,
}

/// The georeferenced images of a folder ([`load_region_folder_with`] with no CRS override).
#[cfg(not(target_arch = "wasm32"))]
pub fn load_region_folder(dir: &Path) -> Result<Vec<(PathBuf, TileGeoref)>> {
    load_region_folder_with(dir, &RegionOptions::default()).map(|r| r.tiles)
}

/// [`discover_region`] of the folder `dir` (not recursive), with paths.
///
/// # Errors
/// As [`discover_region`]; a folder that cannot be listed is [`Error::Io`].
#[cfg(not(target_arch = "wasm32"))]
pub fn load_region_folder_with(dir: &Path, opts: &RegionOptions) -> Result<RegionFolder> {
    let folder = super::file_set::DiskFolder::open(dir)?;
    let found = discover_region(&folder, opts)?;
    Ok(RegionFolder {
        tiles: found.tiles.into_iter().map(|(n, t)| (folder.path(&n), t)).collect(),
        skipped: found.skipped.into_iter().map(|(n, why)| (folder.path(&n), why)).collect(),
    })
}

/// Discovers the georeferenced images of `files`.
///
/// * If one of [`INDEX_FILE_NAMES`] exists, the first present is the whole
///   answer: its rows whose images exist (sizes read from the image headers
///   and checked against the index's width/height columns, if any).
/// * Otherwise every `.tif/.tiff` is read as a GeoTIFF, and every
///   `.png/.jpg/.jpeg` with a sidecar `<stem>.json`, `<stem>_georef.json` or
///   `<name>.json`, or else a world file `<stem>.{pgw,pngw,jgw,jpgw,wld}`
///   (CRS from `<stem>.prj` or [`RegionOptions::crs_override`]), is a tile.
///   A GeoTIFF and a PNG/JPEG with the same stem and the same georeference
///   count once, as the PNG/JPEG (one image described twice would confirm
///   itself); if they disagree, `BadInput`. Images without a georeference are
///   skipped. A GeoTIFF with a GDAL external mask (`<name>.msk`) is
///   `Unsupported`: the mask is not read, and its fill would be described as
///   ground.
///
/// # Errors
/// Errors name the file; a set with no georeferenced image is `BadInput`.
pub fn discover_region(files: &dyn FileSet, opts: &RegionOptions) -> Result<DiscoveredRegion> {
    let folder = Folder { files };
    let out = match INDEX_FILE_NAMES.iter().find(|n| files.contains(n)) {
        Some(index) => folder.tiles_of_index(index)?,
        None => folder.tiles_of_images(opts)?,
    };
    if out.tiles.is_empty() {
        return Err(Error::bad_input(
            files.label(),
            "no georeferenced image found (GeoTIFF, PNG/JPEG + sidecar JSON or world file, map.csv, map_metadata.txt)",
        ));
    }
    Ok(out)
}

/// The file names a world file of an image may have, `<stem>.<ext>`, in order of preference.
const WORLD_FILE_EXTENSIONS: [&str; 5] = ["pgw", "pngw", "jgw", "jpgw", "wld"];

/// The extension of `name`, lower case ("" for none).
fn ext(name: &str) -> String {
    Path::new(name).extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// `name` without its extension.
fn stem(name: &str) -> &str {
    name.rsplit_once('.').map_or(name, |(s, _)| s)
}

fn empty_region() -> DiscoveredRegion {
    DiscoveredRegion { tiles: Vec::new(), skipped: Vec::new() }
}

/// Discovery over one file set.
struct Folder<'a> {
    files: &'a dyn FileSet,
}

impl Folder<'_> {
    fn shown(&self, name: &str) -> String {
        self.files.shown(name)
    }

    fn read_text(&self, name: &str) -> Result<String> {
        read_set_text(self.files, name, crate::files::MAX_TEXT_FILE_BYTES, "text file")
    }

    /// The pixel size of image `name`, from its header.
    fn image_size(&self, name: &str) -> Result<(u32, u32)> {
        let r = FileReader::open(self.files, name)?;
        image::ImageReader::new(std::io::BufReader::new(r))
            .with_guessed_format()
            .map_err(|e| Error::io(self.shown(name), &e))?
            .into_dimensions()
            .map_err(|e| {
                Error::bad_input(self.shown(name), format!("cannot read the image size: {e}"))
            })
    }

    fn with_ext(&self, exts: &[&str]) -> Vec<String> {
        self.files.names().into_iter().filter(|n| exts.contains(&ext(n).as_str())).collect()
    }

    /// An index row's image name, if it is a plain relative path to a file.
    fn listed(&self, name: &str) -> Option<String> {
        let name = name.replace('\\', "/");
        (super::file_set::is_plain_relative(&name) && self.files.contains(&name)).then_some(name)
    }

    /// The tiles of an index file whose images exist, their sizes checked.
    fn tiles_of_index(&self, index: &str) -> Result<DiscoveredRegion> {
        let ictx = self.shown(index);
        let text = self.read_text(index)?;
        let size_of = |name: &str| self.listed(name).and_then(|p| self.image_size(&p).ok());
        let parsed = if index.ends_with(".txt") {
            parse_map_metadata_txt(&text, size_of)
        } else {
            parse_map_csv_index(&text, size_of)
        }
        .context(&ictx)?;
        let mut out = empty_region();
        for m in parsed.missing {
            out.skipped.push((m, format!("listed in {ictx} but absent or unreadable")));
        }
        for t in parsed.tiles {
            let Some(p) = self.listed(&t.name) else {
                out.skipped.push((t.name.clone(), format!("listed in {ictx} but absent")));
                continue;
            };
            let (w, h) = self.image_size(&p)?;
            if (w, h) != (t.width, t.height) {
                return Err(Error::bad_input(
                    ictx.clone(),
                    format!("{} is {w}×{h} px but the index says {}×{}", t.name, t.width, t.height),
                ));
            }
            out.tiles.push((p, t));
        }
        Ok(out)
    }

    /// The GeoTIFFs and the PNG/JPEGs with a sidecar or world file, sorted by name.
    fn tiles_of_images(&self, opts: &RegionOptions) -> Result<DiscoveredRegion> {
        let mut out = empty_region();
        let mut tiffs = self.geotiffs(opts)?;
        for p in self.with_ext(&["png", "jpg", "jpeg"]) {
            let Some(georef) = self.image_georef(&p, opts)? else {
                out.skipped.push((p, "no sidecar JSON or world file".to_owned()));
                continue;
            };
            let tile = self.sized_tile(&p, &georef)?;
            if let Some(i) = tiffs.iter().position(|(tp, _)| stem(tp) == stem(&p)) {
                let (tp, tt) = tiffs.remove(i);
                if (tt.width, tt.height) != (tile.width, tile.height)
                    || !tt.transform.same_as(&tile.transform)
                {
                    return Err(Error::bad_input(
                        self.shown(&p),
                        format!(
                            "its georeference disagrees with the GeoTIFF {} of the same name",
                            self.shown(&tp)
                        ),
                    ));
                }
                out.skipped
                    .push((tp, format!("same pixels and georeference as {}", self.shown(&p))));
            }
            out.tiles.push((p, tile));
        }
        out.tiles.extend(tiffs);
        out.tiles.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(out)
    }

    /// Every `.tif/.tiff` read as a GeoTIFF; `Unsupported` for one with a `.msk` mask.
    fn geotiffs(&self, opts: &RegionOptions) -> Result<Vec<(String, TileGeoref)>> {
        let mut tiffs = Vec::new();
        for p in self.with_ext(&["tif", "tiff"]) {
            if self.files.contains(&format!("{p}.msk")) {
                return Err(Error::unsupported(
                    self.shown(&p),
                    format!(
                        "it has an external no-data mask (GDAL's .msk file), which is not read: \
                         its pixels without data would be described as ground. \
                         {MASK_TO_ALPHA_HINT}"
                    ),
                ));
            }
            let r = std::io::BufReader::new(FileReader::open(self.files, &p)?);
            let g = parse_geotiff_reader(r, opts.crs_override).context(self.shown(&p))?;
            let tile = g.into_tile(p.clone()).context(self.shown(&p))?;
            tiffs.push((p, tile));
        }
        Ok(tiffs)
    }

    /// The georeference of a PNG/JPEG (with the size its sidecar declares, if
    /// any), from its sidecar JSON or else its world file; `None` when it has neither.
    fn image_georef(&self, name: &str, opts: &RegionOptions) -> Result<Option<Sidecar>> {
        let s = stem(name);
        let sidecar = [format!("{s}.json"), format!("{s}_georef.json"), format!("{name}.json")]
            .into_iter()
            .find(|c| self.files.contains(c));
        if let Some(sc) = &sidecar {
            return parse_sidecar(&self.read_text(sc)?).context(self.shown(sc)).map(Some);
        }
        let world = WORLD_FILE_EXTENSIONS
            .into_iter()
            .map(|e| format!("{s}.{e}"))
            .find(|c| self.files.contains(c));
        let Some(wf) = &world else {
            return Ok(None);
        };
        let crs = self.world_file_crs(name, wf, opts)?;
        let transform = parse_world_file(&self.read_text(wf)?, crs).context(self.shown(wf))?;
        Ok(Some(Sidecar { transform, size: None }))
    }

    /// The CRS of an image's world file `wf`: its `.prj`, else the override.
    fn world_file_crs(&self, name: &str, wf: &str, opts: &RegionOptions) -> Result<Crs> {
        let prj = format!("{}.prj", stem(name));
        if self.files.contains(&prj) {
            return parse_prj(&self.read_text(&prj)?).context(self.shown(&prj));
        }
        opts.crs_override.ok_or_else(|| {
            Error::bad_input(
                self.shown(wf),
                format!("world file without a CRS: add {} or set a CRS", self.shown(&prj)),
            )
        })
    }

    /// The tile of image `name`, its size read from the image and checked
    /// against the size its sidecar declares.
    fn sized_tile(&self, name: &str, georef: &Sidecar) -> Result<TileGeoref> {
        let (w, h) = self.image_size(name)?;
        if let Some((dw, dh)) = georef.size.filter(|&d| d != (w, h)) {
            return Err(Error::bad_input(
                self.shown(name),
                format!("image is {w}×{h} px but its sidecar says {dw}×{dh}"),
            ));
        }
        TileGeoref::new(name, w, h, georef.transform).context(self.shown(name))
    }
}

//! Discovery of the georeferenced images of a folder.

use std::path::{Path, PathBuf};

use super::crs::Crs;
use super::geotiff::{parse_geotiff_reader, MASK_TO_ALPHA_HINT};
use super::index::{parse_map_csv_index, parse_map_metadata_txt, INDEX_FILE_NAMES};
use super::sidecar::{parse_sidecar, Sidecar};
use super::tile::TileGeoref;
use super::world_file::{parse_prj, parse_world_file};
use crate::error::{Error, Result, ResultExt};

/// Options for [`load_region_folder_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RegionOptions {
    /// CRS that replaces GeoTIFF GeoKeys and supplies the CRS of world files
    /// without a `.prj` (e.g. `Some(Crs::LocalMetric)` for OrthoLoC).
    pub crs_override: Option<Crs>,
}

/// What [`load_region_folder_with`] found.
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
pub fn load_region_folder(dir: &Path) -> Result<Vec<(PathBuf, TileGeoref)>> {
    load_region_folder_with(dir, &RegionOptions::default()).map(|r| r.tiles)
}

/// Discovers the georeferenced images of `dir` (not recursive).
///
/// * If one of [`INDEX_FILE_NAMES`] exists, the first present is the whole
///   answer: its rows whose images exist (sizes read from the image headers
///   and checked against the index's width/height columns, if any).
/// * Otherwise every `.tif/.tiff` is read as a GeoTIFF, and every
///   `.png/.jpg/.jpeg` with a sidecar `<stem>.json`, `<stem>_georef.json` or
///   `<name>.json`, or else a world file `<stem>.{pgw,pngw,jgw,jpgw,wld}`
///   (CRS from `<stem>.prj` or [`RegionOptions::crs_override`]), is a tile.
///   A GeoTIFF and a PNG/JPEG with the same stem and the same georeference
///   count once, as the PNG/JPEG (the WASM build cannot decode TIFF pixels);
///   if they disagree, `BadInput`. Images without a georeference are skipped.
///   A GeoTIFF with a GDAL external mask (`<name>.msk`) is `Unsupported`: the
///   mask is not read, and its fill would be described as ground.
///
/// Errors name the file; a folder with no georeferenced image is `BadInput`.
pub fn load_region_folder_with(dir: &Path, opts: &RegionOptions) -> Result<RegionFolder> {
    let folder = Folder::list(dir)?;
    let out = match INDEX_FILE_NAMES.iter().map(|n| dir.join(n)).find(|p| p.is_file()) {
        Some(index) => folder.tiles_of_index(&index)?,
        None => folder.tiles_of_images(opts)?,
    };
    if out.tiles.is_empty() {
        return Err(Error::bad_input(
            shown(dir),
            "no georeferenced image found (GeoTIFF, PNG/JPEG + sidecar JSON or world file, map.csv, map_metadata.txt)",
        ));
    }
    Ok(out)
}

/// The file names a world file of an image may have, `<stem>.<ext>`, in order of preference.
const WORLD_FILE_EXTENSIONS: [&str; 5] = ["pgw", "pngw", "jgw", "jpgw", "wld"];

fn shown(p: &Path) -> String {
    p.display().to_string()
}

fn file_name(p: &Path) -> String {
    p.file_name().and_then(|n| n.to_str()).unwrap_or("").to_owned()
}

fn ext(p: &Path) -> String {
    p.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

fn read_text(p: &Path) -> Result<String> {
    crate::files::read_text_bounded(p, crate::files::MAX_TEXT_FILE_BYTES, "text file")
}

/// The pixel size of an image, from its header.
fn image_size(p: &Path) -> Result<(u32, u32)> {
    image::ImageReader::open(p)
        .map_err(|e| Error::io(shown(p), &e))?
        .with_guessed_format()
        .map_err(|e| Error::io(shown(p), &e))?
        .into_dimensions()
        .map_err(|e| Error::bad_input(shown(p), format!("cannot read the image size: {e}")))
}

fn empty_folder() -> RegionFolder {
    RegionFolder { tiles: Vec::new(), skipped: Vec::new() }
}

/// The regular files of a folder, sorted by path.
struct Folder<'a> {
    dir: &'a Path,
    files: Vec<PathBuf>,
}

impl<'a> Folder<'a> {
    fn list(dir: &'a Path) -> Result<Folder<'a>> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| Error::io(shown(dir), &e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file())
            .collect();
        files.sort();
        Ok(Folder { dir, files })
    }

    fn exists(&self, p: &Path) -> bool {
        self.files.iter().any(|f| f == p)
    }

    fn with_ext<'s>(&'s self, exts: &'s [&str]) -> impl Iterator<Item = &'s PathBuf> + 's {
        self.files.iter().filter(move |p| exts.contains(&ext(p).as_str()))
    }

    /// The path of an index row's image, if it is a plain relative path to a file.
    fn listed(&self, name: &str) -> Option<PathBuf> {
        let rel = Path::new(name);
        let safe = rel.components().all(|c| matches!(c, std::path::Component::Normal(_)));
        let p = self.dir.join(rel);
        (safe && p.is_file()).then_some(p)
    }

    /// The tiles of an index file whose images exist, their sizes checked.
    fn tiles_of_index(&self, index: &Path) -> Result<RegionFolder> {
        let ictx = shown(index);
        let text = read_text(index)?;
        let size_of = |name: &str| self.listed(name).and_then(|p| image_size(&p).ok());
        let parsed = if file_name(index).ends_with(".txt") {
            parse_map_metadata_txt(&text, size_of)
        } else {
            parse_map_csv_index(&text, size_of)
        }
        .context(&ictx)?;
        let mut out = empty_folder();
        for m in parsed.missing {
            out.skipped
                .push((self.dir.join(&m), format!("listed in {ictx} but absent or unreadable")));
        }
        for t in parsed.tiles {
            let Some(p) = self.listed(&t.name) else {
                out.skipped.push((self.dir.join(&t.name), format!("listed in {ictx} but absent")));
                continue;
            };
            let (w, h) = image_size(&p)?;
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

    /// The GeoTIFFs and the PNG/JPEGs with a sidecar or world file, sorted by path.
    fn tiles_of_images(&self, opts: &RegionOptions) -> Result<RegionFolder> {
        let mut out = empty_folder();
        let mut tiffs = self.geotiffs(opts)?;
        for p in self.with_ext(&["png", "jpg", "jpeg"]) {
            let Some(georef) = self.image_georef(p, opts)? else {
                out.skipped.push((p.clone(), "no sidecar JSON or world file".to_owned()));
                continue;
            };
            let tile = sized_tile(p, &georef)?;
            if let Some(i) = tiffs.iter().position(|(tp, _)| tp.file_stem() == p.file_stem()) {
                let (tp, tt) = tiffs.remove(i);
                if (tt.width, tt.height) != (tile.width, tile.height)
                    || !tt.transform.same_as(&tile.transform)
                {
                    return Err(Error::bad_input(
                        shown(p),
                        format!(
                            "its georeference disagrees with the GeoTIFF {} of the same name",
                            shown(&tp)
                        ),
                    ));
                }
                out.skipped.push((tp, format!("same pixels and georeference as {}", shown(p))));
            }
            out.tiles.push((p.clone(), tile));
        }
        out.tiles.extend(tiffs);
        out.tiles.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(out)
    }

    /// Every `.tif/.tiff` read as a GeoTIFF; `Unsupported` for one with a `.msk` mask.
    fn geotiffs(&self, opts: &RegionOptions) -> Result<Vec<(PathBuf, TileGeoref)>> {
        let mut tiffs = Vec::new();
        for p in self.with_ext(&["tif", "tiff"]) {
            if self.exists(&self.dir.join(format!("{}.msk", file_name(p)))) {
                return Err(Error::unsupported(
                    shown(p),
                    format!(
                        "it has an external no-data mask (GDAL's .msk file), which is not read: \
                         its pixels without data would be described as ground. \
                         {MASK_TO_ALPHA_HINT}"
                    ),
                ));
            }
            let f = std::fs::File::open(p).map_err(|e| Error::io(shown(p), &e))?;
            let g = parse_geotiff_reader(std::io::BufReader::new(f), opts.crs_override)
                .context(shown(p))?;
            tiffs.push((p.clone(), g.into_tile(file_name(p)).context(shown(p))?));
        }
        Ok(tiffs)
    }

    /// The georeference of a PNG/JPEG (with the size its sidecar declares, if
    /// any), from its sidecar JSON or else its world file; `None` when it has neither.
    fn image_georef(&self, p: &Path, opts: &RegionOptions) -> Result<Option<Sidecar>> {
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let name = file_name(p);
        let sidecar =
            [format!("{stem}.json"), format!("{stem}_georef.json"), format!("{name}.json")]
                .into_iter()
                .map(|n| self.dir.join(n))
                .find(|c| self.exists(c));
        if let Some(s) = &sidecar {
            return parse_sidecar(&read_text(s)?).context(shown(s)).map(Some);
        }
        let world =
            WORLD_FILE_EXTENSIONS.into_iter().map(|e| p.with_extension(e)).find(|c| self.exists(c));
        let Some(wf) = &world else {
            return Ok(None);
        };
        let crs = self.world_file_crs(p, wf, opts)?;
        let transform = parse_world_file(&read_text(wf)?, crs).context(shown(wf))?;
        Ok(Some(Sidecar { transform, size: None }))
    }

    /// The CRS of an image's world file `wf`: its `.prj`, else the override.
    fn world_file_crs(&self, p: &Path, wf: &Path, opts: &RegionOptions) -> Result<Crs> {
        let prj = p.with_extension("prj");
        if self.exists(&prj) {
            return parse_prj(&read_text(&prj)?).context(shown(&prj));
        }
        opts.crs_override.ok_or_else(|| {
            Error::bad_input(
                shown(wf),
                format!("world file without a CRS: add {} or set a CRS", shown(&prj)),
            )
        })
    }
}

/// The tile of image `p`, its size read from the image and checked against
/// the size its sidecar declares.
fn sized_tile(p: &Path, georef: &Sidecar) -> Result<TileGeoref> {
    let (w, h) = image_size(p)?;
    if let Some((dw, dh)) = georef.size.filter(|&d| d != (w, h)) {
        return Err(Error::bad_input(
            shown(p),
            format!("image is {w}×{h} px but its sidecar says {dw}×{dh}"),
        ));
    }
    TileGeoref::new(file_name(p), w, h, georef.transform).context(shown(p))
}

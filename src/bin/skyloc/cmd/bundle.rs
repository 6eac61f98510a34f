//! `skyloc bundle`: reference imagery cut into tiles and described into one
//! region bundle, or a version-1 bundle upgraded.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;
use skyloc::features::extractor::Extractor;
use skyloc::geo::georef::{load_region_folder_with, Crs, RegionOptions, TileGeoref};
use skyloc::region::bundle::{write_bundle, Bundle, BundleLimits, TileInput, TilingInfo};
use skyloc::region::reference::{decode_reference_image, describe_reference_image};
use skyloc::region::tiling::{DEFAULT_TILE_SIDE_M, MAX_TILE_SIDE_M, MIN_TILE_SIDE_M};
use skyloc::{Error, Result, ResultExt};

use crate::io::{load_extractor, read_file, refuse_output_onto_inputs, write_atomically, Input};

/// The region name of folder `dir`: its name, or its parent's for a
/// generic name (`map`, `reference`, `tiles`, `ortho`).
fn region_name(dir: &Path) -> String {
    let name = |p: &Path| p.file_name().and_then(|n| n.to_str()).unwrap_or("region").to_owned();
    let n = name(dir);
    if matches!(n.as_str(), "map" | "reference" | "tiles" | "ortho") {
        dir.parent().map(name).unwrap_or(n)
    } else {
        n
    }
}

/// What `skyloc bundle DIR... --out B` was asked for.
pub struct BundleRequest {
    /// Folders of georeferenced reference imagery, one region each.
    pub dirs: Vec<PathBuf>,
    /// The ONNX model.
    pub model: PathBuf,
    /// The bundle file to write.
    pub out: PathBuf,
    /// `--tile-side-m` values: `SIDE[,SIDE…]` or `FOLDER=SIDE[,SIDE…]`.
    pub tile_side_m: Vec<String>,
    /// Overlap of neighbouring tiles, fraction of the side.
    pub overlap: f64,
    /// Keypoints kept per tile.
    pub max_keypoints: usize,
    /// `--crs` values: `CRS` or `FOLDER=CRS`.
    pub crs: Vec<String>,
    /// One JSON object on stdout.
    pub json: bool,
}

/// Builds the bundle `req` asks for and writes it atomically.
///
/// # Errors
/// Bad flags, an output onto an input, unreadable imagery or model.
pub fn run(req: &BundleRequest) -> Result<()> {
    let t0 = Instant::now();
    let (dirs, out) = (&req.dirs, req.out.as_path());
    let overrides = per_folder("--crs", &req.crs, dirs, |c| Crs::parse(c).context("--crs"))?;
    let sides = per_folder("--tile-side-m", &req.tile_side_m, dirs, parse_sides)?;
    let mut inputs: Vec<Input> = dirs.iter().map(|d| Input::Folder(d)).collect();
    inputs.push(Input::File(&req.model));
    refuse_output_onto_inputs("--out", out, &inputs)?;
    let extractor = load_extractor(&req.model)?;
    let mut records = Vec::new();
    let mut tiling = TilingInfo::new(DEFAULT_TILE_SIDE_M, req.overlap, req.max_keypoints);
    for ((dir, crs_override), sides) in dirs.iter().zip(overrides).zip(sides) {
        let region = region_name(dir);
        let sides = sides.unwrap_or_else(|| vec![DEFAULT_TILE_SIDE_M]);
        if sides != [DEFAULT_TILE_SIDE_M] {
            tiling.region_sides_m.insert(region.clone(), sides.clone());
        }
        let folder = load_region_folder_with(dir, &RegionOptions { crs_override })?;
        let tiles: Vec<Input> = folder.tiles.iter().map(|(p, _)| Input::File(p)).collect();
        refuse_output_onto_inputs("--out", out, &tiles)?;
        let region = Region { name: &region, sides: &sides, tiling: &tiling };
        for (path, georef) in &folder.tiles {
            records.extend(describe_file(&extractor, path, georef, &region)?);
        }
    }
    let bytes = write_bundle(extractor.model(), &tiling, &records)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent.display().to_string(), &e))?;
    }
    write_atomically(out, &bytes)?;
    let secs = t0.elapsed().as_secs_f64();
    if req.json {
        println!(
            "{}",
            json!({"bundle": out.display().to_string(), "tiles": records.len(), "bytes": bytes.len(), "model": extractor.model(), "tiling": tiling, "seconds": secs})
        );
    } else {
        println!(
            "{}: {} tiles, {:.1} MB, model {} ({:.1} s)",
            out.display(),
            records.len(),
            bytes.len() as f64 / 1e6,
            extractor.model().name,
            secs
        );
    }
    Ok(())
}

/// One region of a bundle being built: its name, its tile sides (metres)
/// and the bundle's tiling.
struct Region<'a> {
    name: &'a str,
    sides: &'a [f64],
    tiling: &'a TilingInfo,
}

/// The tiles of the reference image `path` (georeference `georef`) at each
/// of `region`'s sides, described by `extractor`.
fn describe_file(
    extractor: &Extractor,
    path: &Path,
    georef: &TileGeoref,
    region: &Region,
) -> Result<Vec<TileInput>> {
    let bytes =
        read_file(path, skyloc::region::reference::MAX_REFERENCE_IMAGE_BYTES, "reference image")?;
    let (img, nodata) = decode_reference_image(&bytes, &path.display().to_string())?;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("tile");
    let mut records = Vec::new();
    for &side in region.sides {
        // Several sides in one folder: the side goes into the tile names.
        let stem = if region.sides.len() > 1 { format!("{stem}-{side}m") } else { stem.to_owned() };
        let at_side = TilingInfo { tile_side_m: side, ..region.tiling.clone() };
        records.extend(
            describe_reference_image(
                extractor,
                &img,
                nodata.as_ref(),
                georef,
                region.name,
                &stem,
                &at_side,
            )
            .with_context(|| path.display())?,
        );
    }
    Ok(records)
}

/// `skyloc bundle --upgrade OLD --out NEW`: a version-1 bundle rewritten in
/// the current format, features and images unchanged.
///
/// # Errors
/// An output onto the input, an unreadable or damaged bundle.
pub fn upgrade(old: &Path, out: &Path, json: bool) -> Result<()> {
    refuse_output_onto_inputs("--out", out, &[Input::File(old)])?;
    let bytes = read_file(old, skyloc::region::bundle::DEFAULT_MAX_BUNDLE_BYTES, "bundle")?;
    let upgraded = skyloc::region::bundle::upgrade_v1(&bytes).with_context(|| old.display())?;
    let opened = Bundle::from_bytes(&upgraded, &BundleLimits::default())
        .with_context(|| format!("{} (upgraded)", old.display()))?;
    write_atomically(out, &upgraded)?;
    if json {
        println!(
            "{}",
            json!({"bundle": out.display().to_string(), "upgraded_from": old.display().to_string(), "tiles": opened.len(), "bytes": upgraded.len(), "version": opened.version()})
        );
    } else {
        println!(
            "{}: {} tiles, {:.1} MB, format version {} (from {})",
            out.display(),
            opened.len(),
            upgraded.len() as f64 / 1e6,
            opened.version(),
            old.display()
        );
    }
    Ok(())
}

/// The value of `flag` for each of `dirs`: `VALUE` for every folder,
/// `FOLDER=VALUE` for the folder given as `FOLDER` (same path text, or the
/// same folder on disk; it wins over a plain `VALUE`). A `FOLDER=` that names
/// none of `dirs` is an error.
fn per_folder<T: Clone>(
    flag: &str,
    args: &[String],
    dirs: &[PathBuf],
    parse: impl Fn(&str) -> Result<T>,
) -> Result<Vec<Option<T>>> {
    let mut all: Option<T> = None;
    let mut one: Vec<(PathBuf, T)> = Vec::new();
    for a in args {
        match a.split_once('=') {
            Some((dir, v)) => one.push((PathBuf::from(dir), parse(v)?)),
            None => all = Some(parse(a)?),
        }
    }
    let same = |a: &Path, b: &Path| {
        a == b || matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
    };
    if let Some((d, _)) = one.iter().find(|(d, _)| !dirs.iter().any(|x| same(x, d))) {
        return Err(Error::bad_input(flag, format!("{} is not one of the folders", d.display())));
    }
    Ok(dirs
        .iter()
        .map(|d| one.iter().find(|(x, _)| same(x, d)).map(|(_, v)| v.clone()).or(all.clone()))
        .collect())
}

/// Tile sides from `SIDE[,SIDE…]`: metres within [`MIN_TILE_SIDE_M`] ..=
/// [`MAX_TILE_SIDE_M`], no repeats.
fn parse_sides(text: &str) -> Result<Vec<f64>> {
    let mut sides = Vec::new();
    for part in text.split(',') {
        let side: f64 = part.trim().parse().map_err(|_| {
            Error::bad_input("--tile-side-m", format!("{part:?} is not a number of metres"))
        })?;
        if !(MIN_TILE_SIDE_M..=MAX_TILE_SIDE_M).contains(&side) {
            return Err(Error::bad_input(
                "--tile-side-m",
                format!(
                    "{part:?} is outside {MIN_TILE_SIDE_M} ..= {MAX_TILE_SIDE_M} m (a tile side in metres)"
                ),
            ));
        }
        if sides.contains(&side) {
            return Err(Error::bad_input("--tile-side-m", format!("{part:?} is given twice")));
        }
        sides.push(side);
    }
    Ok(sides)
}

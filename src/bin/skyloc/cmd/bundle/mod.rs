//! `skyloc bundle`: reference imagery cut into tiles and described into one
//! region bundle ([`skyloc::region::build`]), or a version-1 bundle upgraded.
//!
//! * `parts.rs`: a large build made in resumable parts, merged at the end.
//! * `progress.rs`: the progress line on stderr.

mod parts;
mod progress;

pub use parts::DEFAULT_PART_TILES;
use progress::ProgressLine;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;
use skyloc::geo::georef::{Crs, DiskFolder, RegionOptions};
use skyloc::imagery::photo::{read_metadata, Limits};
use skyloc::pipeline::localize::footprint_short_side_m;
use skyloc::region::build::{build_bundle, plan_build, BuildOptions, BuildPlan, RegionInput};
use skyloc::region::bundle::{Bundle, BundleLimits, ModelIdentity};
use skyloc::region::tile_side::{auto_sides, AutoSides, SideBasis};
use skyloc::region::tiling::{MAX_TILE_SIDE_M, MIN_TILE_SIDE_M};
use skyloc::{Error, Result, ResultExt};

use crate::io::{
    expand_photo_folders, load_extractor, read_file, read_photo, refuse_output_onto_inputs,
    write_atomically, write_streaming, Input,
};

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
    /// `--tile-side-m` values: `SIDE[,SIDE…]`, `auto`, or `FOLDER=` either.
    pub tile_side_m: Vec<String>,
    /// `--photos`: photos (files or folders) whose footprints choose an
    /// `auto` tile side.
    pub photos: Vec<PathBuf>,
    /// `--shard K/N`: build only that part.
    pub shard: Option<String>,
    /// `--part-tiles`: a build of more tiles is made in resumable parts of
    /// this many ([`parts`]); 0 builds in one pass.
    pub part_tiles: usize,
    /// Overlap of neighbouring tiles, fraction of the side.
    pub overlap: f64,
    /// Keypoints kept per tile.
    pub max_keypoints: usize,
    /// `--crs` values: `CRS` or `FOLDER=CRS`.
    pub crs: Vec<String>,
    /// One JSON object on stdout.
    pub json: bool,
}

/// A `--tile-side-m` value.
#[derive(Clone, Debug, PartialEq)]
enum SideArg {
    /// Chosen from `--photos`, else [`AUTO_SIDES_WITHOUT_PHOTOS_M`].
    Auto,
    /// These sides, metres.
    Sides(Vec<f64>),
}

/// Builds the bundle `req` asks for and writes it atomically.
///
/// # Errors
/// Bad flags, an output onto an input, unreadable imagery or model.
pub fn run(req: &BundleRequest) -> Result<()> {
    let t0 = Instant::now();
    let out = req.out.as_path();
    let auto = auto_sides_of_photos(&req.photos)?;
    let folders = req.dirs.iter().map(|d| DiskFolder::open(d)).collect::<Result<Vec<_>>>()?;
    let (regions, is_auto) = regions_of(req, &folders, &auto)?;
    let mut inputs: Vec<Input> = req.dirs.iter().map(|d| Input::Folder(d)).collect();
    inputs.push(Input::File(&req.model));
    refuse_output_onto_inputs("--out", out, &inputs)?;
    let opts = BuildOptions {
        overlap: req.overlap,
        max_keypoints: req.max_keypoints,
        threads: skyloc::parallel::available_threads(),
        shard: req.shard.as_deref().map(parse_shard).transpose()?,
        ..BuildOptions::default()
    };
    let plan = plan_build(&regions, &opts)?;
    let images: Vec<PathBuf> =
        plan.images.iter().map(|i| folders[i.region].path(&i.file)).collect();
    refuse_output_onto_inputs(
        "--out",
        out,
        &images.iter().map(|p| Input::File(p)).collect::<Vec<_>>(),
    )?;
    let extractor = load_extractor(&req.model)?;
    if !req.json {
        describe_plan(&plan, &regions, &is_auto, &auto, extractor.model());
    }
    create_parent(out)?;
    let in_parts = plan.shard.is_none() && req.part_tiles > 0 && plan.tiles() > req.part_tiles;
    let (tiles, left_out) = if in_parts {
        parts::build_in_parts(&extractor, &regions, &plan, &images, out, req.part_tiles, req.json)?
    } else {
        write_streaming(out, |sink| {
            let mut bar = ProgressLine::new(plan.tile_range().len());
            let built = build_bundle(&extractor, &regions, &plan, sink, &mut |p| {
                bar.update(p);
                Ok(())
            });
            bar.finish();
            built.map(|b| (b.tiles, b.left_out))
        })?
    };
    let bytes = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    let secs = t0.elapsed().as_secs_f64();
    if req.json {
        let sides = sides_json(&regions, &is_auto, &auto);
        let part = plan.shard.map(|(k, n)| format!("{}/{n}", k + 1));
        println!(
            "{}",
            json!({"bundle": out.display().to_string(), "tiles": tiles, "left_out": left_out, "bytes": bytes, "model": extractor.model(), "tiling": plan.tiling, "tile_sides": sides, "skipped": plan.skipped, "part": part, "seconds": secs})
        );
    } else {
        let model = &extractor.model().name;
        let mb = bytes as f64 / 1e6;
        println!("{}: {} tiles, {mb:.1} MB, model {model} ({secs:.1} s)", out.display(), tiles);
    }
    Ok(())
}

/// The regions of `req`'s folders (`folders`, in order), each with its CRS
/// override and sides (`auto` ones from `auto`), and which sides are automatic.
fn regions_of<'f>(
    req: &BundleRequest,
    folders: &'f [DiskFolder],
    auto: &AutoSides,
) -> Result<(Vec<RegionInput<'f>>, Vec<bool>)> {
    let dirs = &req.dirs;
    let overrides = per_folder("--crs", &req.crs, dirs, |c| Crs::parse(c).context("--crs"))?;
    let side_args = per_folder("--tile-side-m", &req.tile_side_m, dirs, parse_side_arg)?;
    let is_auto =
        side_args.iter().map(|s| s.as_ref().is_none_or(|s| *s == SideArg::Auto)).collect();
    let regions = folders
        .iter()
        .zip(dirs)
        .zip(overrides)
        .zip(side_args)
        .map(|(((files, dir), crs_override), side)| RegionInput {
            name: region_name(dir),
            files: files as &dyn skyloc::geo::georef::FileSet,
            options: RegionOptions { crs_override },
            sides_m: match side {
                Some(SideArg::Sides(s)) => s,
                _ => auto.sides_m.clone(),
            },
        })
        .collect();
    Ok((regions, is_auto))
}

/// The sides `--tile-side-m auto` stands for: from the footprints of the
/// photos in `paths` (files, or folders of JPEG/PNG), else the default sides.
fn auto_sides_of_photos(paths: &[PathBuf]) -> Result<AutoSides> {
    let photos = expand_photo_folders(paths)?;
    let mut short = Vec::new();
    for p in &photos {
        let md = read_photo(p).and_then(|b| read_metadata(&b, &Limits::default()));
        if let Some(s) = md.ok().as_ref().and_then(footprint_short_side_m) {
            short.push(s);
        }
    }
    Ok(auto_sides(&short, photos.len()))
}

/// What `tile_sides` says in the JSON output: each region's sides and,
/// where they were chosen automatically, why.
fn sides_json(regions: &[RegionInput], is_auto: &[bool], auto: &AutoSides) -> serde_json::Value {
    regions
        .iter()
        .zip(is_auto)
        .map(|(r, &a)| {
            let basis = a.then(|| serde_json::to_value(&auto.basis).unwrap_or_default());
            json!({"region": r.name, "sides_m": r.sides_m, "auto": basis})
        })
        .collect()
}

/// The plan in words on stderr: regions, sides, tiles, estimated size,
/// files not used.
fn describe_plan(
    plan: &BuildPlan,
    regions: &[RegionInput],
    is_auto: &[bool],
    auto: &AutoSides,
    model: &ModelIdentity,
) {
    for (i, (r, &a)) in regions.iter().zip(is_auto).enumerate() {
        let images = plan.images.iter().filter(|p| p.region == i);
        let tiles: usize = images.clone().map(|p| p.tiles).sum();
        let sides: Vec<String> = r.sides_m.iter().map(|s| format!("{s} m")).collect();
        let why = match (&auto.basis, a) {
            (SideBasis::Photos { photos, .. }, true) => {
                format!(" (from {photos} photos' footprints)")
            }
            (SideBasis::Default { .. }, true) => " (no photos given: several sides)".to_owned(),
            _ => String::new(),
        };
        eprintln!(
            "{}: {} images, tiles of {}{why}: up to {tiles} tiles",
            r.name,
            images.count(),
            sides.join(", ")
        );
    }
    for s in &plan.skipped {
        eprintln!("  not used: {}/{}: {}", s.region, s.file, s.reason);
    }
    eprintln!(
        "planned {} tiles, about {:.0} MB",
        plan.tiles(),
        plan.estimated_bytes(model) as f64 / 1e6
    );
}

/// Creates the folder `out` is written into.
fn create_parent(out: &Path) -> Result<()> {
    match out.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(parent) => {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent.display().to_string(), &e))
        }
        None => Ok(()),
    }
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

/// `--shard K/N` (1 ≤ K ≤ N) as the 0-based `(K − 1, N)`.
fn parse_shard(text: &str) -> Result<(usize, usize)> {
    let bad = || Error::bad_input("--shard", format!("{text:?} is not K/N with 1 ≤ K ≤ N"));
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) =
        (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if k == 0 || k > n {
        return Err(bad());
    }
    Ok((k - 1, n))
}

/// `skyloc bundle --merge PART... --out M`: the parts of a sharded build
/// joined in the order given.
///
/// # Errors
/// An output onto an input, unreadable or damaged parts, parts of different
/// models or tiling options, the same imagery twice.
pub fn merge(parts: &[PathBuf], out: &Path, json: bool) -> Result<()> {
    let inputs: Vec<Input> = parts.iter().map(|p| Input::File(p)).collect();
    refuse_output_onto_inputs("--out", out, &inputs)?;
    let opened = parts
        .iter()
        .map(|p| Bundle::open_path(p, &BundleLimits::default()))
        .collect::<Result<Vec<_>>>()?;
    create_parent(out)?;
    write_streaming(out, |sink| skyloc::region::bundle::merge_into(&opened, sink).map(drop))?;
    let tiles: usize = opened.iter().map(Bundle::len).sum();
    let bytes = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    if json {
        println!(
            "{}",
            json!({"bundle": out.display().to_string(), "parts": parts.len(), "tiles": tiles, "bytes": bytes})
        );
    } else {
        println!(
            "{}: {} tiles from {} parts, {:.1} MB",
            out.display(),
            tiles,
            parts.len(),
            bytes as f64 / 1e6
        );
    }
    Ok(())
}

/// A `--tile-side-m` value: `auto`, or sides as [`parse_sides`] reads them.
fn parse_side_arg(text: &str) -> Result<SideArg> {
    if text.trim().eq_ignore_ascii_case("auto") {
        return Ok(SideArg::Auto);
    }
    parse_sides(text).map(SideArg::Sides)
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

//! A large build in resumable parts. The plan's tiles are cut into runs of
//! `--part-tiles`; each run is built as its own bundle (the part
//! `--shard K/N` builds) into the folder `OUT.parts/`, renamed into place
//! only once whole, and the parts are merged into `OUT` at the end (what
//! `--merge` does): the bytes one pass writes. The same command run again
//! after an interruption keeps every part already written, provided the
//! plan is the one they were made for — the model, the tiling, and every
//! image with its size and modification time, recorded in
//! `OUT.parts/plan.json`; otherwise the folder is emptied and the build
//! starts over. At most one part's work is lost to an interruption.

use std::path::{Path, PathBuf};

use serde_json::json;
use skyloc::region::build::{build_bundle, BuildPlan, BuildProgress, RegionInput};
use skyloc::region::bundle::{merge_into, Bundle, BundleLimits};
use skyloc::{Error, Result};

use crate::io::write_streaming;

use super::progress::ProgressLine;

/// Tiles per part by default: about a minute of building on two cores, and
/// the most an interruption can cost.
pub const DEFAULT_PART_TILES: usize = 512;

/// The file in the parts folder that names the plan its parts belong to.
const PLAN_FILE: &str = "plan.json";

/// The folder a resumable build of `out` keeps its parts in.
pub fn parts_dir(out: &Path) -> PathBuf {
    let name = out.file_name().map_or_else(|| "bundle".into(), |n| n.to_string_lossy());
    out.with_file_name(format!("{name}.parts"))
}

/// Builds `plan` (no shard) in parts of `part_tiles` into `out`, resuming
/// from the parts a previous run of the same plan left (module docs).
/// `images[i]` is the file of `plan.images[i]`. Returns `(tiles written,
/// tiles left out for no data)`; says on stderr what was resumed unless
/// `quiet`.
///
/// # Errors
/// Unreadable imagery, a model failure, an unwritable output or parts
/// folder, or no tile written at all.
pub fn build_in_parts(
    extractor: &skyloc::features::extractor::Extractor,
    regions: &[RegionInput],
    plan: &BuildPlan,
    images: &[PathBuf],
    out: &Path,
    part_tiles: usize,
    quiet: bool,
) -> Result<(usize, usize)> {
    let dir = parts_dir(out);
    let n = plan.tiles().div_ceil(part_tiles.max(1)).max(1);
    let kept = prepare(&dir, &fingerprint(plan, images, extractor, part_tiles)?, quiet)?;
    let parts: Vec<Part> = (0..n)
        .map(|k| {
            let plan = BuildPlan { shard: Some((k, n)), ..plan.clone() };
            let path = dir.join(format!("part-{:05}-of-{n:05}.skyb", k + 1));
            // A part a previous run of this plan finished: its tile count.
            let done = kept
                .then(|| Bundle::open_path(&path, &BundleLimits::default()).ok().map(|b| b.len()))
                .flatten();
            Part { plan, path, done }
        })
        .collect();
    let resumed = parts.iter().filter(|p| p.done.is_some()).count();
    if resumed > 0 && !quiet {
        eprintln!("resuming: {resumed} of {n} parts are already built in {}", dir.display());
    }
    let (tiles, left_out) = build_missing(extractor, regions, &parts)?;
    if tiles == 0 {
        return Err(Error::bad_input(
            "region build",
            "no tile to write: every planned tile is mostly without data",
        ));
    }
    let opened = parts
        .iter()
        .map(|p| Bundle::open_path(&p.path, &BundleLimits::default()))
        .collect::<Result<Vec<_>>>()?;
    write_streaming(out, |sink| merge_into(&opened, sink).map(drop))?;
    drop(opened);
    std::fs::remove_dir_all(&dir).map_err(|e| Error::io(dir.display().to_string(), &e))?;
    Ok((tiles, left_out))
}

/// One part of a build in parts.
struct Part {
    /// The plan of its tiles (a shard of the whole).
    plan: BuildPlan,
    /// Its bundle file in the parts folder.
    path: PathBuf,
    /// Its tiles, when an earlier run built it.
    done: Option<usize>,
}

/// Builds the `parts` not yet done, with one progress line over them all;
/// `(tiles written, tiles left out)` of every part.
fn build_missing(
    extractor: &skyloc::features::extractor::Extractor,
    regions: &[RegionInput],
    parts: &[Part],
) -> Result<(usize, usize)> {
    let missing = parts.iter().filter(|p| p.done.is_none());
    let mut bar = ProgressLine::new(missing.map(|p| p.plan.tile_range().len()).sum());
    let (mut offset, mut tiles, mut left_out) = (0, 0, 0);
    for part in parts {
        let planned = part.plan.tile_range().len();
        let written = match part.done {
            Some(len) => len,
            None => {
                let written = write_streaming(&part.path, |sink| {
                    let built = build_bundle(extractor, regions, &part.plan, sink, &mut |p| {
                        bar.update(&BuildProgress { done: offset + p.done, ..p.clone() });
                        Ok(())
                    });
                    built.map(|b| b.tiles)
                })?;
                offset += planned;
                written
            }
        };
        (tiles, left_out) = (tiles + written, left_out + planned - written);
    }
    bar.finish();
    Ok((tiles, left_out))
}

/// What the parts of a build depend on: the model, the plan and part size,
/// and each image's path, size and modification time.
fn fingerprint(
    plan: &BuildPlan,
    images: &[PathBuf],
    extractor: &skyloc::features::extractor::Extractor,
    part_tiles: usize,
) -> Result<String> {
    let files = images
        .iter()
        .map(|p| {
            let m = std::fs::metadata(p).map_err(|e| Error::io(p.display().to_string(), &e))?;
            let modified = m.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok());
            Ok(json!({"path": p, "bytes": m.len(), "modified_ns": modified.map(|d| d.as_nanos() as u64)}))
        })
        .collect::<Result<Vec<_>>>()?;
    let v =
        json!({"model": extractor.model(), "plan": plan, "part_tiles": part_tiles, "files": files});
    serde_json::to_string_pretty(&v).map_err(|e| Error::internal("parts", e.to_string()))
}

/// Makes `dir` the parts folder of the plan `fingerprint`: kept as it is
/// when it was made for that plan (`true`: its parts may be reused),
/// else emptied and given the new plan file.
fn prepare(dir: &Path, fingerprint: &str, quiet: bool) -> Result<bool> {
    let shown = dir.display().to_string();
    let plan_file = dir.join(PLAN_FILE);
    match std::fs::read_to_string(&plan_file) {
        Ok(old) if old == fingerprint => return Ok(true),
        Ok(_) => {
            if !quiet {
                eprintln!("{shown} holds parts of another plan (inputs or options changed): building again");
            }
            std::fs::remove_dir_all(dir).map_err(|e| Error::io(&shown, &e))?;
        }
        Err(_) => {}
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(&shown, &e))?;
    write_streaming(&plan_file, |w| {
        use std::io::Write;
        w.write_all(fingerprint.as_bytes()).map_err(|e| Error::io(&shown, &e))
    })?;
    Ok(false)
}

//! `skyloc` — the native command-line tool.
//!
//! Subcommands:
//!
//! * `skyloc bundle DIR... --out B` — cut georeferenced imagery into tiles and
//!   precompute their features into one region bundle.
//! * `skyloc locate PHOTO|FOLDER... --bundle B [--csv OUT]` — where was the
//!   drone? One row per photo in the CSV, in order of capture time.
//! * `skyloc match A B` — keypoints, matches, RANSAC inliers, transform A → B.
//! * `skyloc eval --bundle B --queries CSV` — recall@N and position errors.
//! * `skyloc photo PHOTO...` — what skyloc reads from a photo: size, EXIF GNSS,
//!   DJI XMP attitude and altitude, and the camera intrinsics it would use.
//! * `skyloc region DIR` — the georeferenced tiles of a folder, their
//!   footprints and ground sample distance; with `--photos`, where each
//!   photo's own GNSS fix falls on them.
//! * `skyloc pnp FILE` — pooled planar PnP on 2-D ↔ lat/lon correspondences
//!   given as JSON (see `PnpRequest`), printing the position fix.
//!
//! Every subcommand takes `--json` for one machine-readable object on stdout.
//! Exit status: 0 on success, 1 on bad input, 2 on usage errors, 3 internal.

#[cfg(not(target_arch = "wasm32"))]
mod args;
#[cfg(not(target_arch = "wasm32"))]
mod cmd;
#[cfg(not(target_arch = "wasm32"))]
mod csv;
#[cfg(not(target_arch = "wasm32"))]
mod io;

#[cfg(not(target_arch = "wasm32"))]
use std::path::PathBuf;
#[cfg(not(target_arch = "wasm32"))]
use std::process::ExitCode;

#[cfg(not(target_arch = "wasm32"))]
use clap::{Parser, Subcommand};
#[cfg(not(target_arch = "wasm32"))]
use skyloc::{ErrorKind, Result};

#[cfg(not(target_arch = "wasm32"))]
#[derive(Parser)]
#[command(
    name = "skyloc",
    version,
    about = "CurriculumLoc UAV geolocalization: where was the drone?"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[cfg(not(target_arch = "wasm32"))]
#[derive(Subcommand)]
enum Command {
    /// Print what skyloc reads from photos (size, GNSS, DJI XMP, camera intrinsics).
    Photo {
        /// JPEG or PNG photos.
        #[arg(required = true)]
        photos: Vec<PathBuf>,
        /// One JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// List the georeferenced tiles of a folder (GeoTIFF, PNG/JPEG + sidecar, map.csv, ...).
    Region {
        /// Folder of reference imagery.
        dir: PathBuf,
        /// Photos whose own GNSS fix should be placed on the tiles.
        #[arg(long, num_args = 1..)]
        photos: Vec<PathBuf>,
        /// CRS override for files without (or with wrong) CRS tags: `EPSG:n` or `LOCAL`.
        #[arg(long)]
        crs: Option<String>,
        /// One JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Build a region bundle: cut the georeferenced imagery of each folder into tiles and precompute their features.
    Bundle {
        /// Folders of georeferenced reference imagery (one region each).
        #[arg(required_unless_present_any = ["upgrade", "merge"])]
        dirs: Vec<PathBuf>,
        /// Rewrite this version-1 bundle in the current format into `--out` (no folders).
        #[arg(long, conflicts_with = "dirs")]
        upgrade: Option<PathBuf>,
        /// Join the parts of a sharded build (`--shard 1/N` … `N/N`), given in part order, into
        /// `--out` (no folders): the bundle one build would have written.
        #[arg(long, num_args = 1.., conflicts_with_all = ["dirs", "upgrade"])]
        merge: Vec<PathBuf>,
        /// Build only part K of N (`K/N`, 1 ≤ K ≤ N): the K-th of N equal runs of the planned
        /// tiles, a valid bundle of its own; `--merge` joins the N parts.
        #[arg(long)]
        shard: Option<String>,
        /// A build of more tiles than this is made in parts of this many, kept in `OUT.parts/`
        /// until merged: run the same command again after an interruption and it resumes from
        /// the parts already built (0: one pass, not resumable).
        #[arg(long, default_value_t = cmd::bundle::DEFAULT_PART_TILES)]
        part_tiles: usize,
        /// ONNX model (default: $SKYLOC_MODEL or models/skyloc.onnx).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Output bundle file.
        #[arg(long, short)]
        out: PathBuf,
        /// Ground side of a tile, metres: `SIDE` for every folder, or `FOLDER=SIDE` for one
        /// (repeatable). Several sides, `SIDE,SIDE`, make the folder multi-scale. `auto` (the
        /// default): the short side of the ground footprint of the `--photos` (a DJI at 40 m sees
        /// 68 × 38 m: 40), or without photos 40, 100 and 250 m at once.
        #[arg(long)]
        tile_side_m: Vec<String>,
        /// Photos (files or folders) flown over the region: their recorded altitude and field
        /// of view choose the `auto` tile side.
        #[arg(long, num_args = 1..)]
        photos: Vec<PathBuf>,
        /// Overlap of neighbouring tiles, fraction of the side.
        #[arg(long, default_value_t = skyloc::region::tiling::DEFAULT_TILE_OVERLAP)]
        overlap: f64,
        /// Keypoints kept per tile (1 to the 16384 a bundle may hold per tile).
        #[arg(long, default_value_t = skyloc::region::build::DEFAULT_TILE_KEYPOINTS as u64,
              value_parser = clap::value_parser!(u64).range(1..=skyloc::region::bundle::DEFAULT_MAX_KEYPOINTS_PER_TILE))]
        max_keypoints: u64,
        /// CRS override for files without (or with wrong) CRS tags: `EPSG:n` or `LOCAL` for every
        /// folder, or `FOLDER=CRS` for one (repeatable; e.g. `--crs ortholoc-demo/reference=LOCAL`).
        #[arg(long)]
        crs: Vec<String>,
        /// One JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Localize photos against a region bundle.
    Locate {
        /// JPEG or PNG photos, or folders of them (each folder's .jpg, .jpeg and .png files,
        /// any case, by name; not its subfolders).
        #[arg(required = true)]
        photos: Vec<PathBuf>,
        #[command(flatten)]
        pipeline: crate::args::PipelineArgs,
        /// True world → camera pose of the (single) photo, `{"pose_w2c": 3×4}` in the tiles'
        /// CRS metres (OrthoLoC's extrinsics): prints the centre and rotation error.
        #[arg(long)]
        pose_gt: Option<PathBuf>,
        /// Also write one CSV row per photo here, errors included, in order of capture time
        /// (columns: photo, captured, status, latitude_deg, longitude_deg, height_m,
        /// heading_deg, sigma_east_m, sigma_north_m, inliers, gnss_latitude_deg,
        /// gnss_longitude_deg, error_to_gnss_m, reason).
        #[arg(long)]
        csv: Option<PathBuf>,
        /// One JSON object per photo on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Match two images: keypoints, filtered matches, RANSAC inliers and the transform A → B.
    Match {
        /// First image (pixels of A are the transform's source).
        a: PathBuf,
        /// Second image.
        b: PathBuf,
        /// ONNX model (default: $SKYLOC_MODEL or models/skyloc.onnx).
        #[arg(long = "onnx")]
        onnx: Option<PathBuf>,
        /// RANSAC model: euclidean, similarity, affine or projective.
        #[arg(long, default_value = "affine")]
        model: String,
        /// Write a picture of the inlier matches here (PNG).
        #[arg(long)]
        png: Option<PathBuf>,
        /// One JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Evaluate on query photos with ground truth: recall@N, position errors, per-query rows.
    Eval {
        /// CSV: `name,latitude,longitude[,...]` or `name,easting,northing` (with --zone).
        #[arg(long)]
        queries: PathBuf,
        /// Folder of the query photos (default: `images/` beside the CSV, else the CSV's folder).
        #[arg(long)]
        images: Option<PathBuf>,
        /// UTM zone of easting/northing CSVs, e.g. `37N`.
        #[arg(long)]
        zone: Option<String>,
        #[command(flatten)]
        pipeline: crate::args::PipelineArgs,
        /// Also write the per-query rows as CSV.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// One JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Solve a pooled planar PnP from a JSON file of pixel ↔ lat/lon correspondences.
    Pnp {
        /// JSON file (`-` for stdin): {"camera": {...} | "image_size" + "hfov_deg", "points": [...]}.
        file: PathBuf,
        /// One JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

#[cfg(not(target_arch = "wasm32"))]
impl Command {
    /// Whether the command's output is one JSON object (`--json`).
    fn json(&self) -> bool {
        match self {
            Command::Photo { json, .. }
            | Command::Region { json, .. }
            | Command::Pnp { json, .. }
            | Command::Bundle { json, .. }
            | Command::Locate { json, .. }
            | Command::Match { json, .. }
            | Command::Eval { json, .. } => *json,
        }
    }
}

#[cfg(not(target_arch = "wasm32"))]
fn main() -> ExitCode {
    let cli = Cli::parse();
    let json = cli.command.json();
    match dispatch(cli.command) {
        Ok(None) => ExitCode::SUCCESS,
        Ok(Some(worst)) => exit_status(worst),
        Err(e) => {
            if json {
                println!(
                    "{}",
                    serde_json::json!({"status": "error", "kind": e.kind(), "error": e.to_string()})
                );
            } else {
                eprintln!("skyloc: {e}");
            }
            exit_status(e.kind())
        }
    }
}

/// Runs `command`. `Ok(Some(kind))`: the command reported its own failures
/// (`locate` reports each photo's error with it, `eval` each query's) and
/// exits with `kind`'s status, that of the worst.
#[cfg(not(target_arch = "wasm32"))]
fn dispatch(command: Command) -> Result<Option<ErrorKind>> {
    match command {
        Command::Photo { photos, json } => cmd::photo::run(&photos, json),
        Command::Region { dir, photos, crs, json } => {
            cmd::region::run(&dir, &photos, crs.as_deref(), json)
        }
        Command::Pnp { file, json } => cmd::pnp::run(&file, json),
        Command::Bundle { upgrade: Some(old), out, json, .. } => {
            cmd::bundle::upgrade(&old, &out, json)
        }
        Command::Bundle { merge, out, json, .. } if !merge.is_empty() => {
            cmd::bundle::merge(&merge, &out, json)
        }
        Command::Bundle {
            dirs,
            model,
            out,
            tile_side_m,
            photos,
            shard,
            part_tiles,
            overlap,
            max_keypoints,
            crs,
            json,
            ..
        } => cmd::bundle::run(&cmd::bundle::BundleRequest {
            shard,
            part_tiles,
            dirs,
            model: io::model_or_default(model),
            out,
            tile_side_m,
            photos,
            overlap,
            max_keypoints: usize::try_from(max_keypoints).unwrap_or(usize::MAX),
            crs,
            json,
        }),
        Command::Locate { photos, pipeline, pose_gt, csv, json } => {
            return cmd::locate::run(&cmd::locate::LocateRequest {
                photos: &photos,
                args: &pipeline,
                pose_gt: pose_gt.as_deref(),
                csv: csv.as_deref(),
                json,
            });
        }
        Command::Match { a, b, onnx, model, png, json } => {
            cmd::matches::run(&a, &b, &io::model_or_default(onnx), &model, png.as_deref(), json)
        }
        Command::Eval { queries, images, zone, pipeline, csv, json } => {
            return cmd::eval::run(
                &queries,
                images.as_deref(),
                zone.as_deref(),
                &pipeline,
                csv.as_deref(),
                json,
            );
        }
    }
    .map(|()| None)
}

/// The exit status of a failure of `kind`: 3 for an internal error, else 1
/// (2, usage, is clap's own).
#[cfg(not(target_arch = "wasm32"))]
fn exit_status(kind: ErrorKind) -> ExitCode {
    ExitCode::from(match kind {
        ErrorKind::Internal => 3,
        _ => 1,
    })
}

/// The CLI is native only; on wasm32 this binary is an empty shell so that
/// `cargo build --target wasm32-unknown-unknown --tests` still succeeds.
#[cfg(target_arch = "wasm32")]
fn main() {}

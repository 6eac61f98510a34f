//! The subcommands of the `skyloc` tool (see `main.rs`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use serde::{Deserialize, Serialize};
use serde_json::json;
use skyloc::files::{read_bounded, read_stdin_bounded, text_of, MAX_TEXT_FILE_BYTES};
use skyloc::geo::georef::{load_region_folder_with, Crs, RegionOptions, TileGeoref};
use skyloc::geo::projection::LatLon;
use skyloc::imagery::camera::Camera;
use skyloc::imagery::photo::{read_metadata, Limits, PhotoMetadata};
use skyloc::pipeline::position::{fix_from_correspondences, FixParams, GroundCorrespondence};
use skyloc::{Error, ErrorKind, Result, ResultExt};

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
        #[arg(required_unless_present = "upgrade")]
        dirs: Vec<PathBuf>,
        /// Rewrite this version-1 bundle in the current format into `--out` (no folders).
        #[arg(long, conflicts_with = "dirs")]
        upgrade: Option<PathBuf>,
        /// ONNX model (default: $SKYLOC_MODEL or models/skyloc.onnx).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Output bundle file.
        #[arg(long, short)]
        out: PathBuf,
        /// Ground side of a tile, metres: `SIDE` for every folder, or `FOLDER=SIDE` for one
        /// (repeatable; default 100). Several sides, `SIDE,SIDE`, make the folder multi-scale.
        /// Match the footprint of the photos flown there: about √(width × height) on the ground
        /// (a DJI at 40 m sees 68 × 38 m: 50).
        #[arg(long)]
        tile_side_m: Vec<String>,
        /// Overlap of neighbouring tiles, fraction of the side.
        #[arg(long, default_value_t = skyloc::region::tiling::DEFAULT_TILE_OVERLAP)]
        overlap: f64,
        /// Keypoints kept per tile (1 to the 16384 a bundle may hold per tile).
        #[arg(long, default_value_t = 1024,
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
        /// JPEG or PNG photos.
        #[arg(required = true)]
        photos: Vec<PathBuf>,
        #[command(flatten)]
        pipeline: crate::pipeline_cmds::PipelineArgs,
        /// True world → camera pose of the (single) photo, `{"pose_w2c": 3×4}` in the tiles'
        /// CRS metres (OrthoLoC's extrinsics): prints the centre and rotation error.
        #[arg(long)]
        pose_gt: Option<PathBuf>,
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
        pipeline: crate::pipeline_cmds::PipelineArgs,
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

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let json = match &cli.command {
        Command::Photo { json, .. }
        | Command::Region { json, .. }
        | Command::Pnp { json, .. }
        | Command::Bundle { json, .. }
        | Command::Locate { json, .. }
        | Command::Match { json, .. }
        | Command::Eval { json, .. } => *json,
    };
    let result = match cli.command {
        Command::Photo { photos, json } => cmd_photo(&photos, json),
        Command::Region { dir, photos, crs, json } => {
            cmd_region(&dir, &photos, crs.as_deref(), json)
        }
        Command::Pnp { file, json } => cmd_pnp(&file, json),
        Command::Bundle { upgrade: Some(old), out, json, .. } => {
            crate::pipeline_cmds::cmd_upgrade(&old, &out, json)
        }
        Command::Bundle {
            dirs,
            model,
            out,
            tile_side_m,
            overlap,
            max_keypoints,
            crs,
            json,
            ..
        } => {
            let model = model_or_default(model);
            crate::pipeline_cmds::cmd_bundle(
                &dirs,
                &model,
                &out,
                &tile_side_m,
                overlap,
                usize::try_from(max_keypoints).unwrap_or(usize::MAX),
                &crs,
                json,
            )
        }
        Command::Locate { photos, pipeline, pose_gt, json } => {
            // Each photo's error is reported with it; the exit status is that of the worst.
            match crate::pipeline_cmds::cmd_locate(&photos, &pipeline, pose_gt.as_deref(), json) {
                Ok(None) => Ok(()),
                Ok(Some(worst)) => return exit_status(worst),
                Err(e) => Err(e),
            }
        }
        Command::Match { a, b, onnx, model, png, json } => crate::pipeline_cmds::cmd_match(
            &a,
            &b,
            &model_or_default(onnx),
            &model,
            png.as_deref(),
            json,
        ),
        Command::Eval { queries, images, zone, pipeline, csv, json } => {
            crate::pipeline_cmds::cmd_eval(
                &queries,
                images.as_deref(),
                zone.as_deref(),
                &pipeline,
                csv.as_deref(),
                json,
            )
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if json {
                println!(
                    "{}",
                    json!({"status": "error", "kind": e.kind(), "error": e.to_string()})
                );
            } else {
                eprintln!("skyloc: {e}");
            }
            exit_status(e.kind())
        }
    }
}

/// The exit status of a failure of `kind`: 3 for an internal error, else 1
/// (2, usage, is clap's own).
pub fn exit_status(kind: ErrorKind) -> ExitCode {
    ExitCode::from(match kind {
        ErrorKind::Internal => 3,
        _ => 1,
    })
}

/// `model`, else `$SKYLOC_MODEL`, else `models/skyloc.onnx`.
pub fn model_or_default(model: Option<PathBuf>) -> PathBuf {
    model
        .or_else(|| std::env::var_os("SKYLOC_MODEL").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("models/skyloc.onnx"))
}

/// The bytes of `path` (`-`: standard input), at most `limit`; `what` names
/// the kind of file in errors ([`skyloc::files::read_bounded`]).
pub fn read_file(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>> {
    if path.as_os_str() == "-" {
        return read_stdin_bounded(limit, what);
    }
    read_bounded(path, limit, what)
}

/// The UTF-8 text of `path` (`-`: standard input), at most
/// [`MAX_TEXT_FILE_BYTES`], a leading byte-order mark dropped.
pub fn read_text(path: &Path, what: &str) -> Result<String> {
    text_of(read_file(path, MAX_TEXT_FILE_BYTES, what)?, &path.display().to_string(), what)
}

/// The bytes of the photo `path` (`-`: standard input), at most the default
/// [`Limits::max_bytes`].
pub fn read_photo(path: &Path) -> Result<Vec<u8>> {
    read_file(path, Limits::default().max_bytes, "photo")
}

/// An input of a command, for [`refuse_output_onto_inputs`].
pub enum Input<'a> {
    /// A file the command reads.
    File(&'a Path),
    /// A folder whose files the command reads (not its subfolders).
    Folder(&'a Path),
}

/// `BadInput` naming `flag` when the output `out` would replace one of
/// `inputs`: the same file (after resolving links, or the same inode), or a
/// file directly inside an input folder (or the folder itself).
pub fn refuse_output_onto_inputs(flag: &str, out: &Path, inputs: &[Input]) -> Result<()> {
    let resolved = match out.canonicalize() {
        Ok(p) => Some(p),
        // Not there yet: its folder resolved, and its name.
        Err(_) => {
            let parent =
                out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            match (parent.canonicalize(), out.file_name()) {
                (Ok(dir), Some(name)) => Some(dir.join(name)),
                _ => None,
            }
        }
    };
    let refuse = |what: &str, input: &Path| {
        Err(Error::bad_input(
            flag,
            format!(
                "the output {} would replace {what} {}: write it elsewhere",
                out.display(),
                input.display()
            ),
        ))
    };
    for input in inputs {
        match *input {
            Input::File(f) => {
                let same_path =
                    matches!((&resolved, f.canonicalize()), (Some(o), Ok(i)) if *o == i);
                if same_path || same_inode(out, f) {
                    return refuse("the input", f);
                }
            }
            Input::Folder(d) => {
                if let (Some(o), Ok(dir)) = (&resolved, d.canonicalize()) {
                    if *o == dir || o.parent() == Some(dir.as_path()) {
                        return refuse("a file of the input folder", d);
                    }
                }
            }
        }
    }
    Ok(())
}

/// Whether `a` and `b` are the same file on disk (hard links included).
#[cfg(unix)]
fn same_inode(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_inode(_: &Path, _: &Path) -> bool {
    false
}

/// Writes `bytes` to `out` through a temporary file in the same folder,
/// renamed over `out` once complete: a failed or interrupted write leaves
/// any earlier `out` whole.
pub fn write_atomically(out: &Path, bytes: &[u8]) -> Result<()> {
    let shown = out.display().to_string();
    let name = out
        .file_name()
        .ok_or_else(|| Error::bad_input(shown.clone(), "is not a file name"))?
        .to_string_lossy();
    let dir = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, out));
    written.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(shown, &e)
    })
}

#[derive(Serialize)]
struct PhotoReport {
    path: String,
    metadata: PhotoMetadata,
    camera: Camera,
    intrinsics_source: skyloc::imagery::camera::IntrinsicsSource,
    /// The DJI `DewarpData` lens `locate` would dewarp by, if any.
    lens: Option<skyloc::imagery::lens::Lens>,
    /// Why a `DewarpData` calibration would be ignored.
    lens_note: Option<String>,
}

fn photo_report(path: &Path) -> Result<PhotoReport> {
    let bytes = read_photo(path)?;
    let metadata = read_metadata(&bytes, &Limits::default()).with_context(|| path.display())?;
    let (camera, intrinsics_source) = Camera::from_exif(
        metadata.width,
        metadata.height,
        metadata.focal_length_mm,
        metadata.focal_35mm_mm,
        metadata.model.as_deref(),
    )
    .with_context(|| path.display())?;
    let (lens, lens_note) =
        match skyloc::pipeline::localize::dji_lens(&metadata, &camera, intrinsics_source) {
            Ok(l) => (l, None),
            Err(why) => (None, Some(why)),
        };
    Ok(PhotoReport {
        path: path.display().to_string(),
        metadata,
        camera,
        intrinsics_source,
        lens,
        lens_note,
    })
}

fn cmd_photo(photos: &[PathBuf], json: bool) -> Result<()> {
    let reports = photos.iter().map(|p| photo_report(p)).collect::<Result<Vec<_>>>()?;
    if json {
        println!("{}", json!({ "photos": reports }));
        return Ok(());
    }
    for r in &reports {
        let m = &r.metadata;
        println!("{}: {}×{} {:?}", r.path, m.width, m.height, m.format);
        match &m.gps {
            Some(g) => println!(
                "  GNSS       {:.7}, {:.7}  altitude {}",
                g.lat_deg,
                g.lon_deg,
                g.altitude_m.map_or("-".into(), |a| format!("{a:.1} m"))
            ),
            None => println!("  GNSS       none"),
        }
        if let Some(d) = &m.dji {
            println!(
                "  DJI XMP    relative altitude {}  gimbal yaw {} pitch {}",
                fmt_opt(d.relative_altitude_m, "m"),
                fmt_opt(d.gimbal_yaw_deg, "°"),
                fmt_opt(d.gimbal_pitch_deg, "°")
            );
        }
        let c = &r.camera;
        println!(
            "  camera     fx {:.1} fy {:.1} cx {:.1} cy {:.1} px ({:?})",
            c.fx, c.fy, c.cx, c.cy, r.intrinsics_source
        );
        if let Some(l) = &r.lens {
            let (c, d) = (&l.camera, &l.distortion);
            println!(
                "  lens       DewarpData fx {:.1} fy {:.1} cx {:.1} cy {:.1} px, k1 {} k2 {} p1 {} p2 {} k3 {} (locate dewarps by it)",
                c.fx, c.fy, c.cx, c.cy, d.k1, d.k2, d.p1, d.p2, d.k3
            );
        }
        for n in m.notes.iter().chain(&r.lens_note) {
            println!("  note       {n}");
        }
    }
    Ok(())
}

fn fmt_opt(v: Option<f64>, unit: &str) -> String {
    v.map_or("-".into(), |v| format!("{v:.1} {unit}"))
}

fn cmd_region(dir: &Path, photos: &[PathBuf], crs: Option<&str>, json: bool) -> Result<()> {
    let crs_override = crs.map(Crs::parse).transpose().context("--crs")?;
    let region = load_region_folder_with(dir, &RegionOptions { crs_override })?;
    let mut tiles = Vec::new();
    for (path, tile) in &region.tiles {
        // A local metric frame has no latitude/longitude: report its own coordinates.
        let centre = match tile.transform.crs {
            Crs::LocalMetric => {
                let [x, y] = tile.transform.pixel_to_crs(tile.centre_pixel());
                json!({"x": x, "y": y})
            }
            _ => centre_json(tile.centre_latlon().with_context(|| path.display())?),
        };
        let footprint = tile.footprint_m().with_context(|| path.display())?;
        let gsd = tile.ground_sample_distance_m().with_context(|| path.display())?;
        tiles.push(json!({
            "path": path.display().to_string(), "name": tile.name, "width": tile.width, "height": tile.height,
            "crs": format!("{:?}", tile.transform.crs), "centre": centre, "footprint_m": footprint, "gsd_m": gsd,
        }));
    }
    let mut placed = Vec::new();
    for p in photos {
        let r = photo_report(p)?;
        let gps =
            r.metadata.gps.as_ref().map(|g| LatLon { lat_deg: g.lat_deg, lon_deg: g.lon_deg });
        let on: Vec<_> = match gps {
            Some(ll) => region
                .tiles
                .iter()
                .filter(|(_, t)| t.contains_latlon(ll))
                .map(|(_, t)| tile_pixel_json(t, ll))
                .collect::<Result<_>>()?,
            None => Vec::new(),
        };
        placed.push(json!({"photo": r.path, "gnss": gps.map(centre_json), "on_tiles": on}));
    }
    if json {
        let skipped: Vec<_> = region
            .skipped
            .iter()
            .map(|(p, why)| json!({"path": p.display().to_string(), "reason": why}))
            .collect();
        println!("{}", json!({"tiles": tiles, "skipped": skipped, "photos": placed}));
        return Ok(());
    }
    println!("{}: {} georeferenced tile(s)", dir.display(), region.tiles.len());
    for t in &tiles {
        let c = &t["centre"];
        let (a, b) =
            if c.get("lat").is_some() { (&c["lat"], &c["lon"]) } else { (&c["x"], &c["y"]) };
        println!(
            "  {:<24} {}×{} px  centre {:.6}, {:.6}  {:.0} m × {:.0} m  {:.3} m/px",
            t["name"].as_str().unwrap_or(""),
            t["width"],
            t["height"],
            a.as_f64().unwrap_or(f64::NAN),
            b.as_f64().unwrap_or(f64::NAN),
            t["footprint_m"][0].as_f64().unwrap_or(f64::NAN),
            t["footprint_m"][1].as_f64().unwrap_or(f64::NAN),
            t["gsd_m"].as_f64().unwrap_or(f64::NAN)
        );
    }
    for (p, why) in &region.skipped {
        println!("  skipped {}: {why}", p.display());
    }
    for p in &placed {
        let on = p["on_tiles"].as_array().map_or(0, Vec::len);
        println!(
            "  photo {}: GNSS on {on} tile(s) {}",
            p["photo"].as_str().unwrap_or(""),
            p["on_tiles"]
        );
    }
    Ok(())
}

fn centre_json(ll: LatLon) -> serde_json::Value {
    json!({"lat": ll.lat_deg, "lon": ll.lon_deg})
}

fn tile_pixel_json(t: &TileGeoref, ll: LatLon) -> Result<serde_json::Value> {
    let px = t.transform.latlon_to_pixel(ll)?;
    Ok(json!({"tile": t.name, "pixel": px}))
}

/// Input of `skyloc pnp`: a camera and pixel ↔ ground correspondences.
#[derive(Deserialize)]
struct PnpRequest {
    /// Explicit intrinsics, or `image_size` + `hfov_deg`.
    camera: Option<Camera>,
    image_size: Option<(u32, u32)>,
    hfov_deg: Option<f64>,
    /// Pixel (crate convention) and the ground point it sees.
    points: Vec<PnpPoint>,
    #[serde(default)]
    params: FixParams,
}

#[derive(Deserialize)]
struct PnpPoint {
    px: [f64; 2],
    lat: f64,
    lon: f64,
}

fn cmd_pnp(file: &Path, json: bool) -> Result<()> {
    let text = read_text(file, "pnp request")?;
    let req: PnpRequest = serde_json::from_str(&text).map_err(|e| {
        Error::bad_input(file.display().to_string(), skyloc::error::json_reason(&e))
    })?;
    let camera = match (req.camera, req.image_size, req.hfov_deg) {
        (Some(c), _, _) => c,
        (None, Some((w, h)), Some(fov)) => Camera::from_hfov(w, h, fov)?,
        _ => {
            return Err(Error::bad_input(
                "pnp request",
                "give `camera` or both `image_size` and `hfov_deg`",
            ))
        }
    };
    let points: Vec<GroundCorrespondence> = req
        .points
        .iter()
        .map(|p| GroundCorrespondence {
            image_px: p.px,
            ground: LatLon { lat_deg: p.lat, lon_deg: p.lon },
        })
        .collect();
    let fix = fix_from_correspondences(&points, &camera, &req.params)?;
    if json {
        println!(
            "{}",
            serde_json::to_string(&fix).map_err(|e| Error::internal("json", e.to_string()))?
        );
    } else {
        println!("{fix}");
    }
    Ok(())
}

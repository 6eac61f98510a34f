//! The model-driven subcommands: `bundle`, `locate`, `match`, `eval`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use serde_json::json;
use skyloc::error::{excerpt, json_reason};
use skyloc::features::adf::AdfMode;
use skyloc::features::extractor::Extractor;
use skyloc::features::matching::DescriptorSet;
use skyloc::geo::georef::{load_region_folder_with, Crs, RegionOptions};
use skyloc::geo::projection::{from_utm, to_utm, LatLon, LocalFrame, Utm, UtmZone};
use skyloc::geometry::transform2d::TransformModel;
use skyloc::imagery::lens::Distortion;
use skyloc::imagery::photo::{decode_photo, Limits};
use skyloc::pipeline::localize::{
    horizontal_distance_m, Localizer, LocateOptions, LocateReport, Observer, Progress, RerankPrior,
    RotationSearch,
};
use skyloc::pipeline::metrics::{
    camera_centre, error_stats, mahalanobis_2d, pose_error, recall_at_n, PoseError, CHI2_2DOF_95,
    RECALL_N_VALUES, RECALL_RADII_M,
};
use skyloc::pipeline::rerank::{score_candidate, Features, RerankParams, RerankScore};
use skyloc::region::bundle::{write_bundle, Bundle, BundleLimits, TilingInfo};
use skyloc::region::reference::{decode_reference_image, describe_reference_image};
use skyloc::region::tiling::{DEFAULT_TILE_SIDE_M, MAX_TILE_SIDE_M, MIN_TILE_SIDE_M};
use skyloc::{Error, ErrorKind, Result, ResultExt};

use crate::cli::{
    read_file, read_photo, read_text, refuse_output_onto_inputs, write_atomically, Input,
};

/// Shared pipeline switches (the paper's ablations).
#[derive(clap::Args, Clone, Debug)]
pub struct PipelineArgs {
    /// ONNX model (default: $SKYLOC_MODEL or models/skyloc.onnx).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Region bundle made with `skyloc bundle` (default: $SKYLOC_BUNDLE).
    #[arg(long)]
    pub bundle: Option<PathBuf>,
    /// Adaptive distance filter: paper, legacy or off.
    #[arg(long, default_value = "legacy")]
    pub adf: String,
    /// Rerank score: f_dist or f_num.
    #[arg(long, default_value = "f_num")]
    pub score: String,
    /// RANSAC model: euclidean, similarity, affine or projective.
    #[arg(long = "ransac-model", default_value = "affine")]
    pub ransac_model: String,
    /// Rotation search: auto (DJI yaw prior when present, else 4) or a number of evenly spaced rotations.
    #[arg(long, default_value = "auto")]
    pub rotations: String,
    /// Which views are reranked per tile: all, or only the one the global retrieval matched (global).
    #[arg(long, default_value = "all")]
    pub rerank_views: String,
    /// Ignore the relative-altitude scale prior.
    #[arg(long)]
    pub no_scale_prior: bool,
    /// With a DJI yaw, always use both views (yaw and yaw + 180°) instead of the yaw alone first.
    #[arg(long)]
    pub no_yaw_first: bool,
    /// With a bundle of several tile sides, always use every side instead of the one nearest the photo's footprint first.
    #[arg(long)]
    pub no_footprint_level_first: bool,
    /// Describe only the photo's centre where it is larger than the network input at the tiles' scale (default: the whole photo in overlapping crops).
    #[arg(long)]
    pub centre_crop_only: bool,
    /// Solve nadir photos with the general 6-DoF PnP instead of the vertical-known one.
    #[arg(long)]
    pub no_nadir_prior: bool,
    /// Do not let the recorded relative altitude and yaw restrict the pose hypotheses or veto a fix by heading (the altitude still vetoes a fix).
    #[arg(long)]
    pub no_pose_prior: bool,
    /// Do not refuse a fix whose height disagrees with the recorded relative altitude (that altitude is above the take-off point: use this when the photo's ground lies well above or below it).
    #[arg(long)]
    pub no_height_veto: bool,
    /// Where the recorded height and yaw restrict each tile's RANSAC: off, confirmation (a fix short of confirming tiles is judged again by each tile's best consensus under them), selection (ranking and pose too).
    #[arg(long, default_value = "confirmation")]
    pub rerank_prior: String,
    /// Pooled pairs of one photo keypoint within this many metres on the ground count once (0 keeps every pair; default: one tile feature cell).
    #[arg(long)]
    pub merge_radius_m: Option<f64>,
    /// PnP inliers a fix needs to count as localized.
    #[arg(long, default_value_t = skyloc::pipeline::localize::MIN_POSE_INLIERS)]
    pub min_pose_inliers: usize,
    /// Reranked tiles that must each confirm a fix (1 for a bundle of non-overlapping tiles).
    #[arg(long, default_value_t = skyloc::pipeline::localize::MIN_CONFIRMING_TILES)]
    pub min_confirming_tiles: usize,
    /// RANSAC inliers a reranked tile needs to take part in the pose.
    #[arg(long, default_value_t = skyloc::pipeline::localize::MIN_CANDIDATE_INLIERS)]
    pub min_tile_inliers: usize,
    /// Reranked tiles whose inliers are pooled into the pose (paper: 5).
    #[arg(long, default_value_t = skyloc::pipeline::rerank::DEFAULT_TOP_N)]
    pub pose_candidates: usize,
    /// Tiles kept by global retrieval.
    #[arg(long, default_value_t = 50)]
    pub top_k: usize,
    /// Query keypoints kept per view (per crop of a photo described whole).
    #[arg(long, default_value_t = skyloc::pipeline::localize::DEFAULT_QUERY_KEYPOINTS)]
    pub query_keypoints: usize,
    /// Calibrated intrinsics instead of the EXIF estimate: `fx,fy,cx,cy` (photo pixels), optionally
    /// followed by OpenCV's distortion coefficients `k1,k2,p1,p2[,k3[,k4,k5,k6]]`, or a JSON file
    /// with a 3×3 `"intrinsics"` (OpenCV K, as OrthoLoC's) or `fx`, `fy`, `cx`, `cy`, and
    /// optionally `"distortion"` (or `"dist_coeffs"`): a list of 4, 5 or 8 coefficients.
    #[arg(long)]
    pub intrinsics: Option<String>,
    /// Do not dewarp photos by the lens calibration in their DJI XMP (`DewarpData`).
    #[arg(long)]
    pub no_dewarp: bool,
}

impl PipelineArgs {
    pub fn options(&self) -> Result<LocateOptions> {
        let rotations = match self.rotations.as_str() {
            "auto" => RotationSearch::Auto,
            n => RotationSearch::Steps(
                n.parse::<u32>().ok().filter(|n| (1..=36).contains(n)).ok_or_else(|| {
                    Error::bad_input("--rotations", format!("{n:?} is not auto or 1..=36"))
                })?,
            ),
        };
        let rerank_all_views = match self.rerank_views.as_str() {
            "all" => true,
            "global" => false,
            v => {
                return Err(Error::bad_input(
                    "--rerank-views",
                    format!("{v:?} is not all or global"),
                ))
            }
        };
        let mut fix = LocateOptions::default().fix;
        fix.pnp.min_inliers = self.min_pose_inliers.max(skyloc::geometry::pnp::MIN_INLIERS);
        if self.pose_candidates == 0 {
            return Err(Error::bad_input("--pose-candidates", "needs at least one tile"));
        }
        fix.candidates = self.pose_candidates;
        if let Some(r) = self.merge_radius_m {
            if !(r >= 0.0 && r.is_finite()) {
                return Err(Error::bad_input(
                    "--merge-radius-m",
                    format!("{r} is not a finite distance ≥ 0"),
                ));
            }
            fix.merge_radius_m = Some(r);
        }
        let calibration = self.intrinsics.as_deref().map(parse_intrinsics).transpose()?;
        let o = LocateOptions {
            fix,
            rerank: RerankParams {
                adf: self.adf.parse::<AdfMode>()?,
                score: self.score.parse::<RerankScore>()?,
                ransac: skyloc::geometry::ransac::RansacParams {
                    model: self.ransac_model.parse::<TransformModel>()?,
                    ..Default::default()
                },
            },
            rotations,
            rerank_all_views,
            scale_prior: !self.no_scale_prior,
            nadir_prior: !self.no_nadir_prior,
            pose_prior: !self.no_pose_prior,
            height_veto: !self.no_height_veto,
            rerank_prior: match self.rerank_prior.as_str() {
                "off" => RerankPrior::Off,
                "confirmation" => RerankPrior::Confirmation,
                "selection" => RerankPrior::Selection,
                other => {
                    return Err(Error::bad_input(
                        "--rerank-prior",
                        format!("{other:?} is not off, confirmation or selection"),
                    ))
                }
            },
            yaw_first: !self.no_yaw_first,
            footprint_level_first: !self.no_footprint_level_first,
            cover_photo: !self.centre_crop_only,
            global_top_k: self.top_k,
            query_keypoints: self.query_keypoints,
            min_candidate_inliers: self.min_tile_inliers,
            min_confirming_tiles: self.min_confirming_tiles,
            intrinsics: calibration.map(|c| c.0),
            distortion: calibration.and_then(|c| c.1),
            dewarp: !self.no_dewarp,
            ..LocateOptions::default()
        };
        Ok(o)
    }

    pub fn model_path(&self) -> PathBuf {
        crate::cli::model_or_default(self.model.clone())
    }

    pub fn bundle_path(&self) -> Result<PathBuf> {
        self.bundle
            .clone()
            .or_else(|| std::env::var_os("SKYLOC_BUNDLE").map(PathBuf::from))
            .ok_or_else(|| {
                Error::bad_input("--bundle", "give a region bundle (or set SKYLOC_BUNDLE)")
            })
    }

    pub fn localizer(&self) -> Result<Localizer> {
        let extractor = load_extractor(&self.model_path())?;
        let path = self.bundle_path()?;
        // Opened, not read: a version-2 bundle's tile features are read as candidates need them.
        let bundle = Bundle::open_path(&path, &BundleLimits::default())?;
        Localizer::new(extractor, bundle).with_context(|| path.display())
    }
}

/// `fx,fy,cx,cy[,k1,k2,p1,p2[,k3[,k4,k5,k6]]]`, or a JSON file holding a 3×3
/// `"intrinsics"` (OpenCV K) or `fx`, `fy`, `cx`, `cy` numbers, and optionally
/// `"distortion"` / `"dist_coeffs"` (OpenCV's 4, 5 or 8 coefficients).
fn parse_intrinsics(arg: &str) -> Result<([f64; 4], Option<Distortion>)> {
    let what = "--intrinsics";
    let numbers: Vec<Option<f64>> = arg.split(',').map(|t| t.trim().parse::<f64>().ok()).collect();
    if numbers.len() >= 4 && numbers.iter().all(Option::is_some) {
        let v: Vec<f64> = numbers.into_iter().flatten().collect();
        let k = [v[0], v[1], v[2], v[3]];
        let distortion = match v.get(4..) {
            Some(rest) if !rest.is_empty() => {
                Some(Distortion::from_opencv(rest).with_context(|| what.to_string())?)
            }
            _ => None,
        };
        return Ok((k, distortion));
    }
    // Numbers only, but too few (or a comma list with a bad one): not a file name.
    if arg.contains(',') && !Path::new(arg).exists() {
        return Err(Error::bad_input(
            what,
            format!(
                "{}: give fx,fy,cx,cy (4 numbers, then optionally 4, 5 or 8 distortion \
                 coefficients) or a JSON file",
                excerpt(arg)
            ),
        ));
    }
    let path = Path::new(arg);
    let text = read_text(path, "intrinsics JSON")?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::bad_input(path.display().to_string(), json_reason(&e)))?;
    let num = |v: &serde_json::Value| v.as_f64();
    let k = &v["intrinsics"];
    let found = if k.is_array() {
        let at = |r: usize, c: usize| num(&k[r][c]);
        match (at(0, 0), at(1, 1), at(0, 2), at(1, 2), at(0, 1), at(1, 0), at(2, 2)) {
            (Some(fx), Some(fy), Some(cx), Some(cy), Some(s), Some(z), Some(one))
                if s == 0.0 && z == 0.0 && one == 1.0 =>
            {
                Some([fx, fy, cx, cy])
            }
            _ => None,
        }
    } else {
        match (num(&v["fx"]), num(&v["fy"]), num(&v["cx"]), num(&v["cy"])) {
            (Some(fx), Some(fy), Some(cx), Some(cy)) => Some([fx, fy, cx, cy]),
            _ => None,
        }
    };
    let shown = format!("{what} {}", path.display());
    let k = found.ok_or_else(|| {
        Error::bad_input(
            shown.clone(),
            "need a 3×3 \"intrinsics\" K without skew, or numbers fx, fy, cx, cy",
        )
    })?;
    let coefficients =
        ["distortion", "dist_coeffs"].iter().map(|key| &v[*key]).find(|d| !d.is_null());
    let distortion = match coefficients {
        None => None,
        Some(d) => {
            let list: Option<Vec<f64>> = d.as_array().and_then(|a| a.iter().map(num).collect());
            let list = list.ok_or_else(|| {
                Error::bad_input(shown.clone(), "\"distortion\" must be a list of numbers")
            })?;
            Some(Distortion::from_opencv(&list).with_context(|| shown.clone())?)
        }
    };
    Ok((k, distortion))
}

/// A world → camera pose `{"pose_w2c": [[R | t] rows]}` (OrthoLoC's
/// extrinsics file), metres in the bundle tiles' CRS, z up.
pub fn read_pose_w2c(path: &Path) -> Result<([[f64; 3]; 3], [f64; 3])> {
    let shown = path.display().to_string();
    let text = read_text(path, "pose JSON")?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::bad_input(shown.clone(), json_reason(&e)))?;
    let m: Option<Vec<Vec<f64>>> = v["pose_w2c"].as_array().and_then(|rows| {
        rows.iter()
            .map(|r| r.as_array().and_then(|r| r.iter().map(|x| x.as_f64()).collect()))
            .collect()
    });
    match m {
        Some(m) if m.len() >= 3 && m.iter().take(3).all(|r| r.len() == 4) => Ok((
            std::array::from_fn(|i| std::array::from_fn(|j| m[i][j])),
            std::array::from_fn(|i| m[i][3]),
        )),
        _ => Err(Error::bad_input(shown, "need \"pose_w2c\": a 3×4 [R | t] of numbers")),
    }
}

pub fn load_extractor(path: &Path) -> Result<Extractor> {
    let bytes = read_file(path, skyloc::features::inference::MAX_MODEL_BYTES, "model")?;
    let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("model");
    Extractor::from_onnx_bytes(&bytes, name).with_context(|| path.display())
}

/// Wall clock for the pipeline's timings.
pub struct WallClock(Instant);

impl WallClock {
    pub fn new() -> Self {
        WallClock(Instant::now())
    }
}

impl Observer for WallClock {
    fn now_ms(&mut self) -> f64 {
        self.0.elapsed().as_secs_f64() * 1e3
    }
    fn progress(&mut self, _p: Progress) -> Result<()> {
        Ok(())
    }
}

fn region_name(dir: &Path) -> String {
    let name = |p: &Path| p.file_name().and_then(|n| n.to_str()).unwrap_or("region").to_owned();
    let n = name(dir);
    if matches!(n.as_str(), "map" | "reference" | "tiles" | "ortho") {
        dir.parent().map(name).unwrap_or(n)
    } else {
        n
    }
}

#[allow(clippy::too_many_arguments)]
pub fn cmd_bundle(
    dirs: &[PathBuf],
    model: &Path,
    out: &Path,
    tile_side_m: &[String],
    overlap: f64,
    max_keypoints: usize,
    crs: &[String],
    json: bool,
) -> Result<()> {
    let t0 = Instant::now();
    let overrides = per_folder("--crs", crs, dirs, |c| Crs::parse(c).context("--crs"))?;
    let sides = per_folder("--tile-side-m", tile_side_m, dirs, parse_sides)?;
    let mut inputs: Vec<Input> = dirs.iter().map(|d| Input::Folder(d)).collect();
    inputs.push(Input::File(model));
    refuse_output_onto_inputs("--out", out, &inputs)?;
    let extractor = load_extractor(model)?;
    let mut records = Vec::new();
    let mut tiling = TilingInfo::new(DEFAULT_TILE_SIDE_M, overlap, max_keypoints);
    for ((dir, crs_override), sides) in dirs.iter().zip(overrides).zip(sides) {
        let region = region_name(dir);
        let sides = sides.unwrap_or_else(|| vec![DEFAULT_TILE_SIDE_M]);
        if sides != [DEFAULT_TILE_SIDE_M] {
            tiling.region_sides_m.insert(region.clone(), sides.clone());
        }
        let folder = load_region_folder_with(dir, &RegionOptions { crs_override })?;
        let tiles: Vec<Input> = folder.tiles.iter().map(|(p, _)| Input::File(p)).collect();
        refuse_output_onto_inputs("--out", out, &tiles)?;
        for (path, georef) in &folder.tiles {
            let bytes = read_file(
                path,
                skyloc::region::reference::MAX_REFERENCE_IMAGE_BYTES,
                "reference image",
            )?;
            let (img, nodata) = decode_reference_image(&bytes, &path.display().to_string())?;
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("tile");
            for &side in &sides {
                // Several sides in one folder: the side goes into the tile names.
                let stem =
                    if sides.len() > 1 { format!("{stem}-{side}m") } else { stem.to_owned() };
                let at_side = TilingInfo { tile_side_m: side, ..tiling.clone() };
                records.extend(
                    describe_reference_image(
                        &extractor,
                        &img,
                        nodata.as_ref(),
                        georef,
                        &region,
                        &stem,
                        &at_side,
                    )
                    .with_context(|| path.display())?,
                );
            }
        }
    }
    let bytes = write_bundle(extractor.model(), &tiling, &records)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent.display().to_string(), &e))?;
    }
    write_atomically(out, &bytes)?;
    let secs = t0.elapsed().as_secs_f64();
    if json {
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

/// `skyloc bundle --upgrade OLD --out NEW`: a version-1 bundle rewritten in
/// the current format, features and images unchanged.
pub fn cmd_upgrade(old: &Path, out: &Path, json: bool) -> Result<()> {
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

/// Localizes each of `photos`, printing its report or its error; a photo
/// that cannot be read or located does not stop the others. `Ok(None)` when
/// every photo was located (localized or not), else the worst kind of the
/// photos' errors (internal over any other); `Err` for what fails them all
/// (options, the bundle, the model, the pose file).
pub fn cmd_locate(
    photos: &[PathBuf],
    args: &PipelineArgs,
    pose_gt: Option<&Path>,
    json: bool,
) -> Result<Option<ErrorKind>> {
    let opts = args.options()?;
    let truth = match pose_gt {
        Some(_) if photos.len() != 1 => {
            return Err(Error::bad_input("--pose-gt", "give exactly one photo with a pose"))
        }
        Some(p) => Some(read_pose_w2c(p)?),
        None => None,
    };
    let loc = args.localizer()?;
    let mut worst: Option<ErrorKind> = None;
    for p in photos {
        let located = read_photo(p).and_then(|bytes| {
            loc.locate(&bytes, &Limits::default(), &opts, &mut WallClock::new())
                .with_context(|| p.display())
        });
        let report = match located {
            Ok(r) => r,
            Err(e) => {
                if json {
                    println!(
                        "{}",
                        json!({"photo": p.display().to_string(), "status": "error", "kind": e.kind(), "error": e.to_string()})
                    );
                } else {
                    eprintln!("skyloc: {e}");
                }
                if worst != Some(ErrorKind::Internal) {
                    worst = Some(e.kind());
                }
                continue;
            }
        };
        let pose_error = truth.as_ref().and_then(|(r, t)| pose_error_of(&report, r, t));
        if json {
            let mut v = serde_json::to_value(&report)
                .map_err(|e| Error::internal("report", e.to_string()))?;
            v["photo"] = json!(p.display().to_string());
            v["top5_names"] = json!(report.top5.iter().map(|c| c.name.clone()).collect::<Vec<_>>());
            if let Some((r, t)) = &truth {
                v["true_centre"] = json!(camera_centre(r, t));
                v["pose_error"] = json!(pose_error);
            }
            println!("{v}");
        } else {
            print_report(p, &report);
            if let Some((r, t)) = &truth {
                let c = camera_centre(r, t);
                match pose_error {
                    Some(e) => println!(
                        "  vs true pose: centre {:.2} m (horizontal {:.2} m, height {:+.2} m), rotation {:.2}°",
                        e.centre_m, e.horizontal_m, e.height_m, e.rotation_deg
                    ),
                    None => println!(
                        "  vs true pose: no pose to compare (true centre {:.2}, {:.2}, {:.2})",
                        c[0], c[1], c[2]
                    ),
                }
            }
        }
    }
    Ok(worst)
}

/// The error of a localized report's pose against a true world → camera pose
/// in the top tile's CRS metres (`None` when not localized).
fn pose_error_of(r: &LocateReport, rot: &[[f64; 3]; 3], t: &[f64; 3]) -> Option<PoseError> {
    let (p, h, est) = (r.position_crs?, r.height_m?, r.rotation_w2c?);
    Some(pose_error([p.x, p.y, h], &est, camera_centre(rot, t), rot))
}

fn print_report(p: &Path, r: &LocateReport) {
    println!("{}", p.display());
    match (r.lat, r.lon, r.position_crs) {
        (Some(a), Some(b), _) => println!(
            "  localized   {a:.7}, {b:.7}  height {:.1} m  heading {:.1}°",
            r.height_m.unwrap_or(f64::NAN),
            r.heading_deg.unwrap_or(f64::NAN)
        ),
        (_, _, Some(p)) if r.status == skyloc::pipeline::localize::LocateStatus::Localized => {
            println!(
                "  localized   x {:.2}, y {:.2} ({})  height {:.1} m  heading {:.1}°",
                p.x,
                p.y,
                p.crs,
                r.height_m.unwrap_or(f64::NAN),
                r.heading_deg.unwrap_or(f64::NAN)
            )
        }
        _ => println!("  not localized: {}", r.reason.as_deref().unwrap_or("")),
    }
    if let Some(e) = r.gps_error_m {
        println!("  error vs photo GNSS {e:.2} m");
    }
    println!(
        "  inliers {} of {}; top-5 {:?}",
        r.inliers,
        r.correspondences,
        r.top5.iter().map(|c| (c.name.as_str(), c.inliers)).collect::<Vec<_>>()
    );
    let t = &r.timings_ms;
    println!(
        "  ms: decode {:.0} features {:.0} global {:.1} rerank {:.0} pnp {:.1} total {:.0}",
        t.decode, t.features, t.global, t.rerank, t.pnp, t.total
    );
}

#[derive(Serialize)]
struct MatchOut {
    a: String,
    b: String,
    keypoints: [usize; 2],
    matches: usize,
    inlier_count: usize,
    transform: Option<[f64; 9]>,
    model: String,
    inliers: Vec<[[f64; 2]; 2]>,
}

pub fn cmd_match(
    a: &Path,
    b: &Path,
    model: &Path,
    ransac_model: &str,
    png: Option<&Path>,
    json: bool,
) -> Result<()> {
    if let Some(png) = png {
        refuse_output_onto_inputs(
            "--png",
            png,
            &[Input::File(a), Input::File(b), Input::File(model)],
        )?;
    }
    let ex = load_extractor(model)?;
    let load = |p: &Path| -> Result<image::RgbImage> {
        Ok(decode_photo(&read_photo(p)?, &Limits::default()).with_context(|| p.display())?.image)
    };
    let (ia, ib) = (load(a)?, load(b)?);
    let (fa, fb) = (ex.describe_tile(&ia, 0)?, ex.describe_tile(&ib, 0)?);
    let params = RerankParams {
        ransac: skyloc::geometry::ransac::RansacParams {
            model: ransac_model.parse()?,
            ..Default::default()
        },
        ..Default::default()
    };
    let qa = Features {
        keypoints: &fa.keypoints.positions,
        descriptors: DescriptorSet::new(&fa.keypoints.descriptors, fa.keypoints.dim)?,
        image_size: ia.dimensions(),
    };
    let qb = Features {
        keypoints: &fb.keypoints.positions,
        descriptors: DescriptorSet::new(&fb.keypoints.descriptors, fb.keypoints.dim)?,
        image_size: ib.dimensions(),
    };
    let c = score_candidate(&qa, &qb, 0, 0, &params)?;
    let out = MatchOut {
        a: a.display().to_string(),
        b: b.display().to_string(),
        keypoints: [fa.keypoints.len(), fb.keypoints.len()],
        matches: c.matches,
        inlier_count: c.inliers.len(),
        transform: c.transform.as_ref().map(|t| t.to_row_major()),
        model: params.ransac.model.name().into(),
        inliers: c.inliers.iter().map(|p| [p.query_px, p.tile_px]).collect(),
    };
    if let Some(png) = png {
        draw_matches(&ia, &ib, &out.inliers, png)?;
    }
    if json {
        println!(
            "{}",
            serde_json::to_string(&out).map_err(|e| Error::internal("match", e.to_string()))?
        );
    } else {
        println!(
            "{} keypoints / {} keypoints, {} matches, {} inliers ({})",
            out.keypoints[0], out.keypoints[1], out.matches, out.inlier_count, out.model
        );
        if let Some(t) = out.transform {
            println!(
                "transform A→B [{:.4} {:.4} {:.2}; {:.4} {:.4} {:.2}; {:.6} {:.6} {:.4}]",
                t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8]
            );
        }
    }
    Ok(())
}

/// Both images side by side at a common height of at most 800 px, inlier pairs joined by lines.
fn draw_matches(
    a: &image::RgbImage,
    b: &image::RgbImage,
    pairs: &[[[f64; 2]; 2]],
    out: &Path,
) -> Result<()> {
    let h = 800u32.min(a.height().max(b.height()));
    let sa = f64::from(h) / f64::from(a.height());
    let sb = f64::from(h) / f64::from(b.height());
    let ra = image::imageops::resize(
        a,
        ((f64::from(a.width()) * sa).round() as u32).max(1),
        h,
        image::imageops::FilterType::Triangle,
    );
    let rb = image::imageops::resize(
        b,
        ((f64::from(b.width()) * sb).round() as u32).max(1),
        h,
        image::imageops::FilterType::Triangle,
    );
    let mut canvas = image::RgbImage::new(ra.width() + rb.width(), h);
    image::imageops::replace(&mut canvas, &ra, 0, 0);
    image::imageops::replace(&mut canvas, &rb, i64::from(ra.width()), 0);
    for (k, [pa, pb]) in pairs.iter().enumerate() {
        let colour = image::Rgb([
            (50 + k * 67 % 200) as u8,
            (255 - k * 31 % 200) as u8,
            (k * 97 % 255) as u8,
        ]);
        let (x0, y0) = (pa[0] * sa, pa[1] * sa);
        let (x1, y1) = (pb[0] * sb + f64::from(ra.width()), pb[1] * sb);
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            if x >= 0.0 && y >= 0.0 && (x as u32) < canvas.width() && (y as u32) < canvas.height() {
                canvas.put_pixel(x as u32, y as u32, colour);
            }
        }
    }
    let shown = out.display().to_string();
    let format = image::ImageFormat::from_path(out).map_err(|e| {
        Error::bad_input(shown.clone(), format!("no image format for its extension: {e}"))
    })?;
    let mut bytes = Vec::new();
    canvas
        .write_to(&mut std::io::Cursor::new(&mut bytes), format)
        .map_err(|e| Error::bad_input(shown.clone(), e.to_string()))?;
    write_atomically(out, &bytes)
}

/// One ground-truth query row.
struct Query {
    name: String,
    truth: LatLon,
}

/// Reads `name,latitude,longitude[,...]` (header names `filename`/`name`,
/// `latitude`/`lat`, `longitude`/`lon`) or `name,easting,northing` with `zone`.
fn read_queries(csv: &Path, zone: Option<&str>) -> Result<Vec<Query>> {
    let text = read_text(csv, "query CSV")?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> =
        lines.next().unwrap_or("").split(',').map(|h| h.trim().to_ascii_lowercase()).collect();
    let col = |names: &[&str]| header.iter().position(|h| names.contains(&h.as_str()));
    let name_c = col(&["filename", "name", "image", "file"])
        .ok_or_else(|| Error::bad_input(csv.display().to_string(), "no filename/name column"))?;
    let ll = (col(&["latitude", "lat"]), col(&["longitude", "lon"]));
    let en = (col(&["easting", "e"]), col(&["northing", "n"]));
    let zone = zone.map(parse_zone).transpose()?;
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let ctx = || format!("{} row {}", csv.display(), i + 2);
        let num = |c: usize| -> Result<f64> {
            f.get(c)
                .and_then(|v| v.parse::<f64>().ok())
                .ok_or_else(|| Error::bad_input(ctx(), format!("column {} is not a number", c + 1)))
        };
        let name =
            f.get(name_c).ok_or_else(|| Error::bad_input(ctx(), "missing name"))?.to_string();
        if !is_plain_relative(Path::new(&name)) {
            return Err(Error::bad_input(
                ctx(),
                format!(
                    "query name {} is not a plain relative path inside the images folder \
                     (no \"..\", not absolute)",
                    excerpt(&name)
                ),
            ));
        }
        let truth = match (ll, en, zone) {
            ((Some(a), Some(b)), _, _) => LatLon::new(num(a)?, num(b)?).with_context(ctx)?,
            (_, (Some(e), Some(n)), Some(z)) => {
                from_utm(&Utm { zone: z, easting_m: num(e)?, northing_m: num(n)? })
                    .with_context(ctx)?
            }
            (_, (Some(_), Some(_)), None) => {
                return Err(Error::bad_input(
                    csv.display().to_string(),
                    "easting/northing need --zone (e.g. 37N)",
                ))
            }
            _ => {
                return Err(Error::bad_input(
                    csv.display().to_string(),
                    "no latitude/longitude or easting/northing columns",
                ))
            }
        };
        out.push(Query { name, truth });
    }
    Ok(out)
}

/// Whether `p` is a non-empty relative path of plain names (`.` allowed,
/// no `..`, no root or drive prefix).
fn is_plain_relative(p: &Path) -> bool {
    use std::path::Component;
    p.components().any(|c| matches!(c, Component::Normal(_)))
        && p.components().all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
}

/// The photo of query `name` inside `images` (canonical: `root`); `BadInput`
/// when it resolves outside it (a symbolic link out of the folder).
fn query_photo_path(images: &Path, root: &Path, name: &str) -> Result<PathBuf> {
    let path = images.join(name);
    match path.canonicalize() {
        Ok(real) if !real.starts_with(root) => Err(Error::bad_input(
            format!("query {}", excerpt(name)),
            format!("resolves outside the images folder {}", images.display()),
        )),
        // A missing file is reported when it is read.
        _ => Ok(path),
    }
}

fn parse_zone(z: &str) -> Result<UtmZone> {
    let (num, hemi) = z.split_at(z.len().saturating_sub(1));
    let n: u8 =
        num.parse().map_err(|_| Error::bad_input("--zone", format!("{z:?} is not like 37N")))?;
    match hemi {
        "N" | "n" => UtmZone::new(n, true),
        "S" | "s" => UtmZone::new(n, false),
        _ => Err(Error::bad_input("--zone", format!("{z:?} is not like 37N"))),
    }
}

#[derive(Serialize)]
struct EvalRow {
    name: String,
    status: String,
    lat: Option<f64>,
    lon: Option<f64>,
    error_m: Option<f64>,
    /// The error in standard deviations of the reported covariance
    /// ([`mahalanobis_2d`]); within √[`CHI2_2DOF_95`] it lies inside the 95 % ellipse.
    error_sigmas: Option<f64>,
    inliers: usize,
    top1_tile: Option<String>,
    top1_inliers: usize,
    global_top1_distance_m: Option<f64>,
    reason: Option<String>,
    total_ms: f64,
}

pub fn cmd_eval(
    queries_csv: &Path,
    images: Option<&Path>,
    zone: Option<&str>,
    args: &PipelineArgs,
    csv_out: Option<&Path>,
    json: bool,
) -> Result<()> {
    let opts = args.options()?;
    let queries = read_queries(queries_csv, zone)?;
    let base = csv_dir(queries_csv);
    let images = images.map(Path::to_path_buf).unwrap_or_else(|| {
        if base.join("images").is_dir() {
            base.join("images")
        } else {
            base.clone()
        }
    });
    let root = images.canonicalize().map_err(|e| Error::io(images.display().to_string(), &e))?;
    let photo_paths = queries
        .iter()
        .map(|q| query_photo_path(&images, &root, &q.name))
        .collect::<Result<Vec<_>>>()?;
    if let Some(out) = csv_out {
        let (bundle, model) = (args.bundle_path().ok(), args.model_path());
        let mut inputs = vec![Input::File(queries_csv), Input::File(&model)];
        inputs.extend(bundle.as_deref().map(Input::File));
        inputs.extend(args.intrinsics.as_deref().map(|i| Input::File(Path::new(i))));
        inputs.extend(photo_paths.iter().map(|p| Input::File(p)));
        refuse_output_onto_inputs("--csv", out, &inputs)?;
    }
    let loc = args.localizer()?;
    // Tiles of a local metric frame have no latitude/longitude (None): never positives.
    let centres: Vec<Option<LatLon>> = loc
        .bundle()
        .georefs()
        .iter()
        .map(|g| (g.transform.crs != Crs::LocalMetric).then(|| g.centre_latlon()).transpose())
        .collect::<Result<_>>()?;
    let zone0 = to_utm(
        queries.first().map(|q| q.truth).ok_or_else(|| Error::bad_input("queries", "none"))?,
    )?
    .zone;
    let planar = |p: LatLon| -> Result<[f64; 2]> {
        let u = skyloc::geo::projection::to_utm_in(p, zone0)?;
        Ok([u.easting_m, u.northing_m])
    };
    // Tiles of other regions cannot be expressed in the queries' UTM zone; they are placed
    // far away (never positives), which is what they are.
    let db: Vec<[f64; 2]> = centres
        .iter()
        .map(|c| c.and_then(|c| planar(c).ok()).unwrap_or([FAR_AWAY_M, FAR_AWAY_M]))
        .collect();
    let mut rows = Vec::new();
    let (mut ranked_global, mut ranked_rerank, mut qpos) = (Vec::new(), Vec::new(), Vec::new());
    for (q, path) in queries.iter().zip(&photo_paths) {
        let bytes = read_photo(path)?;
        let r = loc
            .locate(&bytes, &Limits::default(), &opts, &mut WallClock::new())
            .with_context(|| path.display())?;
        let mut rr: Vec<usize> = r.top5.iter().map(|c| c.tile_id).collect();
        rr.extend(
            r.global_top50
                .iter()
                .map(|h| h.tile_id)
                .filter(|t| !r.top5.iter().any(|c| c.tile_id == *t)),
        );
        ranked_global.push(r.global_top50.iter().map(|h| h.tile_id).collect::<Vec<_>>());
        ranked_rerank.push(rr);
        qpos.push(planar(q.truth)?);
        let error_m = match (r.lat, r.lon) {
            (Some(a), Some(b)) => horizontal_distance_m(LatLon { lat_deg: a, lon_deg: b }, q.truth),
            _ => None,
        };
        let error_sigmas = match (r.lat, r.lon, r.covariance_m2) {
            (Some(a), Some(b), Some(cov)) => {
                let e = LocalFrame::from_latlon(q.truth)?
                    .latlon_to_local(LatLon { lat_deg: a, lon_deg: b })?;
                mahalanobis_2d(e, cov)
            }
            _ => None,
        };
        let top1 = r.top5.first();
        rows.push(EvalRow {
            name: q.name.clone(),
            status: if r.lat.is_some() { "localized".into() } else { "not_localized".into() },
            lat: r.lat,
            lon: r.lon,
            error_m,
            error_sigmas,
            inliers: r.inliers,
            top1_tile: top1.map(|c| c.name.clone()),
            top1_inliers: top1.map_or(0, |c| c.inliers),
            global_top1_distance_m: r
                .global_top50
                .first()
                .and_then(|h| centres.get(h.tile_id))
                .and_then(|&c| horizontal_distance_m(c?, q.truth)),
            reason: r.reason.clone(),
            total_ms: r.timings_ms.total,
        });
        if !json {
            eprintln!(
                "{}: {} error {}",
                q.name,
                rows.last().map_or("", |r| r.status.as_str()),
                error_m.map_or("-".into(), |e| format!("{e:.2} m"))
            );
        }
    }
    let mut recall = serde_json::Map::new();
    for radius in RECALL_RADII_M {
        let g = recall_at_n(&ranked_global, &qpos, &db, &RECALL_N_VALUES, radius)?;
        let r = recall_at_n(&ranked_rerank, &qpos, &db, &RECALL_N_VALUES, radius)?;
        recall.insert(format!("global@{radius}m"), json!(g));
        recall.insert(format!("reranked@{radius}m"), json!(r));
    }
    let stats = error_stats(&rows.iter().map(|r| r.error_m).collect::<Vec<_>>());
    let sigmas: Vec<f64> = rows.iter().filter_map(|r| r.error_sigmas).collect();
    let inside_95 = sigmas.iter().filter(|d| **d * **d <= CHI2_2DOF_95).count();
    let coverage = json!({"with_covariance": sigmas.len(), "inside_95_ellipse": inside_95});
    let options =
        serde_json::to_value(&opts).map_err(|e| Error::internal("options", e.to_string()))?;
    if let Some(out) = csv_out {
        let mut s = String::from("name,status,lat,lon,error_m,inliers,top1_tile,top1_inliers,global_top1_distance_m,total_ms\n");
        for r in &rows {
            let o = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.8}"));
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{:.1}\n",
                r.name,
                r.status,
                o(r.lat),
                o(r.lon),
                o(r.error_m),
                r.inliers,
                r.top1_tile.clone().unwrap_or_default(),
                r.top1_inliers,
                o(r.global_top1_distance_m),
                r.total_ms
            );
        }
        write_atomically(out, s.as_bytes())?;
    }
    if json {
        println!(
            "{}",
            json!({"queries": rows, "recall_n": RECALL_N_VALUES, "recall": recall, "error": stats, "covariance": coverage, "options": options})
        );
        return Ok(());
    }
    println!(
        "{:<16} {:<14} {:>9} {:>8} {:<34}",
        "query", "status", "error_m", "inliers", "top-1 tile"
    );
    for r in &rows {
        println!(
            "{:<16} {:<14} {:>9} {:>8} {:<34}",
            r.name,
            r.status,
            r.error_m.map_or("-".into(), |e| format!("{e:.2}")),
            r.inliers,
            r.top1_tile.clone().unwrap_or_default()
        );
    }
    println!("recall@{:?}", RECALL_N_VALUES);
    for (k, v) in &recall {
        println!("  {k:<16} {v}");
    }
    let f = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
    println!(
        "localized {}/{} ({:.0} %); error m: mean {} median {} RMSE {} max {}",
        stats.localized,
        stats.queries,
        stats.percent_localized,
        f(stats.mean_m),
        f(stats.median_m),
        f(stats.rmse_m),
        f(stats.max_m)
    );
    println!(
        "ground truth inside the fix's 95 % ellipse: {inside_95} of {} localized",
        sigmas.len()
    );
    Ok(())
}

/// Planar position used for tiles outside the queries' UTM zone, metres.
const FAR_AWAY_M: f64 = 1e10;

fn csv_dir(p: &Path) -> PathBuf {
    p.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

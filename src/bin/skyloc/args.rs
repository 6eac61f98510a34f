//! [`PipelineArgs`]: the pipeline switches `locate` and `eval` share, and
//! the [`LocateOptions`] they stand for.

use std::path::{Path, PathBuf};

use skyloc::error::{excerpt, json_reason};
use skyloc::features::adf::AdfMode;
use skyloc::geometry::transform2d::TransformModel;
use skyloc::imagery::lens::Distortion;
use skyloc::pipeline::localize::{
    Localizer, LocateOptions, PriorOptions, RerankPrior, RotationSearch, TrustOptions, ViewOptions,
};
use skyloc::pipeline::position::PositionParams;
use skyloc::pipeline::rerank::{RerankParams, RerankScore};
use skyloc::region::bundle::{Bundle, BundleLimits};
use skyloc::{Error, Result, ResultExt};

use crate::io::{load_extractor, model_or_default, read_text};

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
    /// Tiles reranked at once, one thread each (default: every core). The result is the same
    /// for any count.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
    pub threads: Option<u64>,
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
    /// The pipeline settings these flags stand for (the defaults of
    /// [`LocateOptions`] for every flag not given).
    ///
    /// # Errors
    /// [`Error::BadInput`] naming the flag whose value is not one it takes.
    pub fn options(&self) -> Result<LocateOptions> {
        // Checked in this order: the first bad flag is the one reported.
        let rotations = self.rotation_search()?;
        let rerank_all_views = self.rerank_all_views()?;
        let position = self.position_params()?;
        let calibration = self.intrinsics.as_deref().map(parse_intrinsics).transpose()?;
        let defaults = LocateOptions::default();
        Ok(LocateOptions {
            position,
            rerank: RerankParams {
                adf: self.adf.parse::<AdfMode>()?,
                score: self.score.parse::<RerankScore>()?,
                ransac: skyloc::geometry::ransac::RansacParams {
                    model: self.ransac_model.parse::<TransformModel>()?,
                    ..Default::default()
                },
            },
            view: ViewOptions {
                rotations,
                rerank_all_views,
                yaw_first: !self.no_yaw_first,
                footprint_level_first: !self.no_footprint_level_first,
                cover_photo: !self.centre_crop_only,
                query_keypoints: self.query_keypoints,
                intrinsics: calibration.map(|c| c.0),
                distortion: calibration.and_then(|c| c.1),
                dewarp: !self.no_dewarp,
            },
            prior: PriorOptions {
                scale_prior: !self.no_scale_prior,
                nadir_prior: !self.no_nadir_prior,
                pose_prior: !self.no_pose_prior,
                rerank_prior: self.rerank_prior()?,
            },
            trust: TrustOptions {
                height_veto: !self.no_height_veto,
                min_candidate_inliers: self.min_tile_inliers,
                min_confirming_tiles: self.min_confirming_tiles,
            },
            global_top_k: self.top_k,
            threads: self.threads.map_or_else(skyloc::parallel::available_threads, |t| t as usize),
            ..defaults
        })
    }

    /// `--rotations`: `auto` or 1 to 36 evenly spaced rotations.
    fn rotation_search(&self) -> Result<RotationSearch> {
        Ok(match self.rotations.as_str() {
            "auto" => RotationSearch::Auto,
            n => RotationSearch::Steps(
                n.parse::<u32>().ok().filter(|n| (1..=36).contains(n)).ok_or_else(|| {
                    Error::bad_input("--rotations", format!("{n:?} is not auto or 1..=36"))
                })?,
            ),
        })
    }

    /// `--rerank-views`: `all` (true) or `global`.
    fn rerank_all_views(&self) -> Result<bool> {
        match self.rerank_views.as_str() {
            "all" => Ok(true),
            "global" => Ok(false),
            v => Err(Error::bad_input("--rerank-views", format!("{v:?} is not all or global"))),
        }
    }

    /// `--rerank-prior`: `off`, `confirmation` or `selection`.
    fn rerank_prior(&self) -> Result<RerankPrior> {
        match self.rerank_prior.as_str() {
            "off" => Ok(RerankPrior::Off),
            "confirmation" => Ok(RerankPrior::Confirmation),
            "selection" => Ok(RerankPrior::Selection),
            other => Err(Error::bad_input(
                "--rerank-prior",
                format!("{other:?} is not off, confirmation or selection"),
            )),
        }
    }

    /// The pose settings: `--min-pose-inliers`, `--pose-candidates`,
    /// `--merge-radius-m` over the defaults.
    fn position_params(&self) -> Result<PositionParams> {
        let mut position = LocateOptions::default().position;
        position.pnp.min_inliers = self.min_pose_inliers.max(skyloc::geometry::pnp::MIN_INLIERS);
        if self.pose_candidates == 0 {
            return Err(Error::bad_input("--pose-candidates", "needs at least one tile"));
        }
        position.candidates = self.pose_candidates;
        if let Some(r) = self.merge_radius_m {
            if !(r >= 0.0 && r.is_finite()) {
                return Err(Error::bad_input(
                    "--merge-radius-m",
                    format!("{r} is not a finite distance ≥ 0"),
                ));
            }
            position.merge_radius_m = Some(r);
        }
        Ok(position)
    }

    /// `--model`, else `$SKYLOC_MODEL`, else `models/skyloc.onnx`.
    pub fn model_path(&self) -> PathBuf {
        model_or_default(self.model.clone())
    }

    /// `--bundle`, else `$SKYLOC_BUNDLE`.
    ///
    /// # Errors
    /// [`Error::BadInput`] when neither is given.
    pub fn bundle_path(&self) -> Result<PathBuf> {
        self.bundle
            .clone()
            .or_else(|| std::env::var_os("SKYLOC_BUNDLE").map(PathBuf::from))
            .ok_or_else(|| {
                Error::bad_input("--bundle", "give a region bundle (or set SKYLOC_BUNDLE)")
            })
    }

    /// The model and the bundle, joined.
    ///
    /// # Errors
    /// An unreadable model or bundle, or a bundle made with another model.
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

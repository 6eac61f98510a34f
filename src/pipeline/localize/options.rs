//! Settings of [`super::Localizer::locate`]: how the photo is seen
//! ([`ViewOptions`]), which of its recorded metadata constrain the solve
//! ([`PriorOptions`]), and what a pose must pass to be reported
//! ([`TrustOptions`]).

use crate::geometry::pnp::PnpParams;
use crate::imagery::lens::Distortion;
use crate::pipeline::position::PositionParams;
use crate::pipeline::rerank::RerankParams;
use crate::pipeline::retrieval::DEFAULT_GLOBAL_TOP_K;

use super::trust::{MIN_CANDIDATE_INLIERS, MIN_CONFIRMING_TILES, MIN_POSE_INLIERS};

/// Query keypoints kept per view (highest scores).
pub const DEFAULT_QUERY_KEYPOINTS: usize = 1024;

/// Rotations tried without a yaw prior, every 45°: the network matches views
/// within about ±10–20° of the truth, so 90° steps leave most headings
/// between views (measured on Brighton with the yaw ignored: 4 steps
/// localize 3 of 12 photos, 8 steps 8 of 12, 16 steps also 8 at twice the
/// cost). Each step is one network pass and one rerank: 8 steps cost 6.6×
/// a single view natively.
pub const DEFAULT_ROTATION_STEPS: u32 = 8;

/// Seed of the tiles' RANSAC ([`LocateOptions::seed`]).
pub const DEFAULT_SEED: u64 = 0x5EED_0001;

/// Which in-plane rotations of the photo are tried.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationSearch {
    /// With a DJI yaw: north-up and north-up + 180°; otherwise
    /// [`DEFAULT_ROTATION_STEPS`] evenly spaced rotations.
    Auto,
    /// `n` evenly spaced rotations (1 = the photo as it is), ignoring yaw.
    Steps(u32),
}

/// Where the photo's priors restrict the tiles' RANSAC
/// ([`PriorOptions::rerank_prior`]; the priors: the recorded relative
/// altitude as a scale range, [`super::plausible_heights_m`], and with the
/// automatic rotation search the recorded yaw as a turn within
/// [`super::HEADING_PRIOR_TOLERANCE_DEG`] of the view's).
///
/// Why the confirmation only: a tile at the orthophoto's edge shares a strip
/// with the photo, and its free RANSAC can settle on a distorted affine of
/// chance matches that outnumbers its right consensus; it then does not
/// confirm the right pose, and under the priors it does. Restricting the
/// ranking and the pose too (`Selection`) makes each tile report its best
/// prior-consistent chance consensus, which the pose's own height and heading
/// checks cannot tell from a right one (the ablation rows of
/// `docs/results.md`; `docs/design.md`, "Trust checks").
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RerankPrior {
    /// Nowhere: each tile's RANSAC admits every transform of its model.
    Off,
    /// Only in the confirmation (the default): ranking and pose use the free
    /// RANSAC, and when a fix is short of [`MIN_CONFIRMING_TILES`] each tile
    /// of its place that does not confirm it by its free consensus is judged
    /// again by its best consensus among the transforms the priors admit (it
    /// confirms when the pose reprojects most of that, at least
    /// [`MIN_CANDIDATE_INLIERS`]). So this only adds confirmations to the free
    /// rule. Costs one more RANSAC per tile of the place, for such fixes only.
    Confirmation,
    /// In the ranking, the pose and the confirmation.
    Selection,
}

/// Settings of [`super::Localizer::locate`].
///
/// Serialized flat: the fields of [`ViewOptions`], [`PriorOptions`] and
/// [`TrustOptions`] sit beside the others (the `options` object of
/// `skyloc eval --json`), and [`LocateOptions::position`] is named `fix`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LocateOptions {
    /// Tiles kept by global retrieval (paper: 50).
    pub global_top_k: usize,
    /// How the photo is turned into query views.
    #[serde(flatten)]
    pub view: ViewOptions,
    /// Which recorded metadata of the photo constrain the solve.
    #[serde(flatten)]
    pub prior: PriorOptions,
    /// What a pose must pass to be reported as localized.
    #[serde(flatten)]
    pub trust: TrustOptions,
    /// Reranking settings (ADF, RANSAC model and threshold, score).
    pub rerank: RerankParams,
    /// Pose settings (pooled candidates: paper 5).
    #[serde(rename = "fix")]
    pub position: PositionParams,
    /// RANSAC seed.
    pub seed: u64,
    /// Retrieved tiles reranked at once, one thread each (native; the
    /// WebAssembly build uses one). The report is the same whatever the
    /// count, so it is not part of the serialized options.
    #[serde(skip)]
    pub threads: usize,
}

/// How the photo is turned into query views ([`LocateOptions::view`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ViewOptions {
    /// Query keypoints per view.
    pub query_keypoints: usize,
    /// Rotation search.
    pub rotations: RotationSearch,
    /// Rerank every view against every retrieved tile (default), or only the
    /// view whose global descriptor was nearest to the tile (1/views of the cost;
    /// relies on the global descriptor telling rotations apart).
    pub rerank_all_views: bool,
    /// With a DJI yaw ([`RotationSearch::Auto`]): localize with the recorded
    /// yaw's view alone first and add the 180° view only when that gives no
    /// trusted fix (half the work when the tag is right; some DJI yaw tags
    /// are off by 180°).
    pub yaw_first: bool,
    /// With a scale prior and a bundle of several scale levels: localize
    /// against the level whose tile side is nearest the photo's footprint
    /// (√(width · height) on the ground) first, and bring in the other
    /// levels only when that gives no trusted fix. Each level is one more
    /// network pass per rotation and one more set of tiles to rerank
    /// (measured, `cargo bench --bench locate`: DJI_0033 against the default
    /// bundle 1.63 s with every level, 1.33 s with its own level first).
    pub footprint_level_first: bool,
    /// With a scale prior, where the photo at the tiles' scale is larger
    /// than the network input, describe all of it in overlapping crops
    /// ([`crate::features::views::View::covering`]) instead of its centre
    /// alone (one network pass per crop, and as many more query keypoints
    /// to match).
    pub cover_photo: bool,
    /// Calibrated intrinsics `[fx, fy, cx, cy]` of the photo in its decoded,
    /// orientation-applied pixels (crate pixel convention, as OpenCV's K),
    /// replacing the EXIF estimate.
    pub intrinsics: Option<[f64; 4]>,
    /// With [`ViewOptions::intrinsics`]: the same calibration's lens
    /// distortion (OpenCV's coefficients for that K); the views are then
    /// dewarped ([`crate::imagery::lens`]). Without intrinsics it is refused.
    pub distortion: Option<Distortion>,
    /// Dewarp photos by the lens calibration DJI stores in their XMP
    /// (`DewarpData`, [`super::dji_lens`]) when no intrinsics are given.
    pub dewarp: bool,
}

/// Which recorded metadata of the photo constrain the solve
/// ([`LocateOptions::prior`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PriorOptions {
    /// Use relative altitude ÷ focal length as the scale prior when the photo has them.
    pub scale_prior: bool,
    /// Solve nadir photos (DJI gimbal pitch within
    /// [`super::NADIR_SOLVER_TOLERANCE_DEG`] of −90°) with the vertical known.
    pub nadir_prior: bool,
    /// Let the photo's recorded height above take-off (DJI relative
    /// altitude, [`super::plausible_heights_m`]) and, with the automatic
    /// rotation search, its recorded yaw (within
    /// [`super::HEADING_PRIOR_TOLERANCE_DEG`] of the yaw axis) restrict the
    /// nadir solver's RANSAC hypotheses and veto a fix that contradicts them.
    /// The recorded height vetoes a fix either way, unless
    /// [`TrustOptions::height_veto`] is off.
    pub pose_prior: bool,
    /// With [`PriorOptions::pose_prior`]: where the recorded height (as a
    /// scale range) and yaw (as a turn within
    /// [`super::HEADING_PRIOR_TOLERANCE_DEG`]) restrict each tile's RANSAC too
    /// ([`crate::pipeline::rerank::score_candidate_with_prior`]).
    pub rerank_prior: RerankPrior,
}

/// What a pose must pass to be reported as localized
/// ([`LocateOptions::trust`]; the pose's own PnP checks are in
/// [`LocateOptions::position`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TrustOptions {
    /// Minimum RANSAC inliers for a candidate to count.
    pub min_candidate_inliers: usize,
    /// Reranked tiles that must confirm a fix ([`MIN_CONFIRMING_TILES`]).
    pub min_confirming_tiles: usize,
    /// Refuse a fix whose height lies outside the
    /// [`super::plausible_heights_m`] of the photo's recorded relative
    /// altitude. That altitude is above the take-off point, not above the
    /// ground in the photo: where the two lie at different levels (a take-off
    /// from a hill or a roof), the right pose is refused — measured on
    /// DJI_0033 (40 m up) with its altitude tag rewritten to 28 m: 213 PnP
    /// inliers at 39 m, refused; with the veto off it is localized as with
    /// the true tag. Switch it off for such flights; the default keeps it, as
    /// it refuses wrong-scale consensus.
    pub height_veto: bool,
}

impl Default for LocateOptions {
    fn default() -> Self {
        LocateOptions {
            global_top_k: DEFAULT_GLOBAL_TOP_K,
            view: ViewOptions::default(),
            prior: PriorOptions::default(),
            trust: TrustOptions::default(),
            rerank: RerankParams::default(),
            position: PositionParams {
                pnp: PnpParams { min_inliers: MIN_POSE_INLIERS, ..Default::default() },
                ..PositionParams::default()
            },
            seed: DEFAULT_SEED,
            threads: 1,
        }
    }
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            query_keypoints: DEFAULT_QUERY_KEYPOINTS,
            rotations: RotationSearch::Auto,
            rerank_all_views: true,
            yaw_first: true,
            footprint_level_first: true,
            cover_photo: true,
            intrinsics: None,
            distortion: None,
            dewarp: true,
        }
    }
}

impl Default for PriorOptions {
    fn default() -> Self {
        PriorOptions {
            scale_prior: true,
            nadir_prior: true,
            pose_prior: true,
            rerank_prior: RerankPrior::Confirmation,
        }
    }
}

impl Default for TrustOptions {
    fn default() -> Self {
        TrustOptions {
            min_candidate_inliers: MIN_CANDIDATE_INLIERS,
            min_confirming_tiles: MIN_CONFIRMING_TILES,
            height_veto: true,
        }
    }
}

//! The whole CurriculumLoc pipeline for one photo against a region bundle:
//! decode → query views (scale and rotation priors) → network → global top-K
//! → rerank (ADF + RANSAC + F_num) → pooled PnP per place → trust checks
//! (the photo's recorded height and yaw, and [`MIN_CONFIRMING_TILES`] tiles
//! that each confirm the pose on their own) → fix.
//!
//! The library reads no clock: the caller's [`Observer`] supplies the time
//! for the per-stage timings and receives progress (it can cancel by
//! returning an error), so the same code runs natively and in a Web Worker.

use crate::error::{Error, Result, ResultExt};
use crate::features::extractor::{Extractor, ImageFeatures};
use crate::features::keypoints::TEST_STRIDE;
use crate::features::matching::DescriptorSet;
use crate::features::views::{ShrunkPhoto, View};
use crate::geo::georef::{Crs, TileGeoref};
use crate::geo::projection::{to_utm, LatLon};
use crate::geometry::pnp::nadir::{axis_difference_deg, NadirPrior};
use crate::imagery::camera::{Camera, IntrinsicsSource};
use crate::imagery::lens::{Distortion, Lens};
use crate::imagery::photo::{decode_photo, Limits, Photo, PhotoMetadata};
use crate::pipeline::position::{position_fix, CrsPosition, Fix, FixParams, FixStatus};
use crate::pipeline::rerank::{
    score_candidate_with_prior, Features, RankedCandidate, RerankParams, RerankScore,
    TransformPrior,
};
use crate::pipeline::retrieval::{top_k, DEFAULT_GLOBAL_TOP_K};
use crate::region::bundle::{Bundle, TileFeatures};
use std::sync::Arc;

/// Query keypoints kept per view (highest scores).
pub const DEFAULT_QUERY_KEYPOINTS: usize = 1024;

/// A reranked candidate needs at least this many RANSAC inliers to take part
/// in the pose: fewer are what random matches give an affine RANSAC.
pub const MIN_CANDIDATE_INLIERS: usize = 8;

/// A pose needs at least this many PnP inliers to be reported as localized
/// (the PnP solver itself needs 6; a pooled RANSAC over spurious matches
/// reaches 6 too often — measured on Brighton with a weak model: one photo
/// "localized" 34 m off with 6 inliers).
pub const MIN_POSE_INLIERS: usize = 12;

/// When the photo records its height above the take-off point, the PnP
/// height may differ from it by at most this fraction ...
pub const MAX_HEIGHT_DISAGREEMENT: f64 = 0.35;

/// ... or this many metres, whichever is larger (take-off point vs ground
/// under the photo, barometer drift).
pub const MIN_HEIGHT_TOLERANCE_M: f64 = 8.0;

/// Candidates pool their inliers into one pose only when their tiles lie
/// within this distance (metres) of the best supported tile.
pub const POOL_RADIUS_M: f64 = 1000.0;

/// Pooled pairs of one photo keypoint whose ground points lie within this
/// many tile feature cells (stride [`TEST_STRIDE`] network pixels at the
/// pooled tiles' network GSD; 0.7 m for Brighton's 40 m tiles) are one observation:
/// overlapping tiles detect the same ground feature to within about a cell
/// ([`crate::pipeline::position::merge_duplicates`]).
pub const DUPLICATE_RADIUS_CELLS: f64 = 1.0;

/// Largest angle (degrees) between a fix's heading and the axis of the
/// photo's recorded yaw: the network matches views within about ±10° of
/// the truth (ship_v8 trained its rotations there) and DJI compass/gimbal
/// yaw is good to a few degrees, apart from the known 180° flips the axis
/// allows. A consensus that needs a larger turn than the view it came from
/// was rotated by is not one the network can have produced.
pub const HEADING_PRIOR_TOLERANCE_DEG: f64 = 15.0;

/// A fix needs at least this many reranked tiles that each confirm its pose
/// on their own: the pose reprojects, within its PnP threshold, at least as
/// many of the tile's RANSAC inliers as a tile needs to take part at all
/// ([`MIN_CANDIDATE_INLIERS`]), and at least half of them. Bundles are cut
/// with half overlap ([`crate::region::tiling::DEFAULT_TILE_OVERLAP`]), so the
/// ground a photo shows is in two or more tiles, each with its own keypoints
/// and its own RANSAC; a consensus that only one tile produces is what
/// chance matches or repeated structure give. Measured: every wrong fix our
/// photos produced under any rerank setting (the aero-vloc query 178–263 m
/// off in its own suburb, the same query "found" in a Brighton-only bundle,
/// a Brighton photo placed in the aero-vloc map) had one confirming tile;
/// right fixes had 2–9, the second best with 12–33 agreeing inliers. The
/// agreeing-inlier floor matters: without the pose prior one Brighton photo
/// was placed in the Turku map on 12 inliers, "confirmed" by the half-
/// overlapping neighbour tile with 6 of its 9 inliers — the same chance
/// matches on the shared ground. Set it to 1 for a bundle of non-overlapping
/// tiles.
pub const MIN_CONFIRMING_TILES: usize = 2;

/// Rotations tried without a yaw prior, every 45°: the network matches views
/// within about ±10–20° of the truth, so 90° steps leave most headings
/// between views (measured on Brighton with the yaw ignored: 4 steps
/// localize 3 of 12 photos, 8 steps 8 of 12, 16 steps also 8 at twice the
/// cost). Each step is one network pass and one rerank: 8 steps cost 6.6×
/// a single view natively.
pub const DEFAULT_ROTATION_STEPS: u32 = 8;

/// Tiles whose network GSDs (ground metres per network pixel) lie within
/// this fraction of the finest of them share one scale level: one set of
/// query views. A bundle cut at one tile side has one level (edge tiles
/// differ by rounding only); a multi-scale bundle, or one whose regions were
/// cut at different sides, has one level per side.
pub const SCALE_LEVEL_TOLERANCE: f64 = 0.1;

/// Gimbal pitch (degrees, −90 = nadir) within this of nadir lets relative
/// altitude ÷ focal length stand for the photo's ground sample distance.
pub const NADIR_PITCH_TOLERANCE_DEG: f64 = 20.0;

/// A DJI gimbal pitch within this of −90° (degrees) lets the pose be solved
/// as a nadir camera ([`crate::geometry::pnp::nadir`]): the tilt it ignores moves the
/// centre by at most height · tan(3°) ≈ 2 m at 40 m. Gimbals hold their
/// commanded pitch to well under a degree.
pub const NADIR_SOLVER_TOLERANCE_DEG: f64 = 3.0;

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
/// ([`LocateOptions::rerank_prior`]; the priors: the recorded relative
/// altitude as a scale range, [`plausible_heights_m`], and with the automatic
/// rotation search the recorded yaw as a turn within
/// [`HEADING_PRIOR_TOLERANCE_DEG`] of the view's).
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

/// Settings of [`Localizer::locate`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LocateOptions {
    /// Tiles kept by global retrieval (paper: 50).
    pub global_top_k: usize,
    /// Query keypoints per view.
    pub query_keypoints: usize,
    /// Rotation search.
    pub rotations: RotationSearch,
    /// Rerank every view against every retrieved tile (default), or only the
    /// view whose global descriptor was nearest to the tile (1/views of the cost;
    /// relies on the global descriptor telling rotations apart).
    pub rerank_all_views: bool,
    /// Use relative altitude ÷ focal length as the scale prior when the photo has them.
    pub scale_prior: bool,
    /// Reranking settings (ADF, RANSAC model and threshold, score).
    pub rerank: RerankParams,
    /// Minimum RANSAC inliers for a candidate to count.
    pub min_candidate_inliers: usize,
    /// Reranked tiles that must confirm a fix ([`MIN_CONFIRMING_TILES`]).
    pub min_confirming_tiles: usize,
    /// Pose settings (pooled candidates: paper 5).
    pub fix: FixParams,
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
    /// ([`View::covering`]) instead of its centre alone (one network pass
    /// per crop, and as many more query keypoints to match).
    pub cover_photo: bool,
    /// Solve nadir photos (DJI gimbal pitch within
    /// [`NADIR_SOLVER_TOLERANCE_DEG`] of −90°) with the vertical known.
    pub nadir_prior: bool,
    /// Let the photo's recorded height above take-off (DJI relative
    /// altitude, [`plausible_heights_m`]) and, with the automatic rotation
    /// search, its recorded yaw (within [`HEADING_PRIOR_TOLERANCE_DEG`] of
    /// the yaw axis) restrict the nadir solver's RANSAC hypotheses and veto
    /// a fix that contradicts them. The recorded height vetoes a fix either
    /// way, unless [`LocateOptions::height_veto`] is off.
    pub pose_prior: bool,
    /// Refuse a fix whose height lies outside the [`plausible_heights_m`] of
    /// the photo's recorded relative altitude. That altitude is above the
    /// take-off point, not above the ground in the photo: where the two lie
    /// at different levels (a take-off from a hill or a roof), the right pose
    /// is refused — measured on DJI_0033 (40 m up) with its altitude tag
    /// rewritten to 28 m: 213 PnP inliers at 39 m, refused; with the veto off
    /// it is localized as with the true tag. Switch it off for such flights;
    /// the default keeps it, as it refuses wrong-scale consensus.
    pub height_veto: bool,
    /// With [`LocateOptions::pose_prior`]: where the recorded height (as a
    /// scale range) and yaw (as a turn within [`HEADING_PRIOR_TOLERANCE_DEG`])
    /// restrict each tile's RANSAC too
    /// ([`crate::pipeline::rerank::score_candidate_with_prior`]).
    pub rerank_prior: RerankPrior,
    /// Calibrated intrinsics `[fx, fy, cx, cy]` of the photo in its decoded,
    /// orientation-applied pixels (crate pixel convention, as OpenCV's K),
    /// replacing the EXIF estimate.
    pub intrinsics: Option<[f64; 4]>,
    /// With [`LocateOptions::intrinsics`]: the same calibration's lens
    /// distortion (OpenCV's coefficients for that K); the views are then
    /// dewarped ([`crate::imagery::lens`]). Without intrinsics it is refused.
    pub distortion: Option<Distortion>,
    /// Dewarp photos by the lens calibration DJI stores in their XMP
    /// (`DewarpData`, [`dji_lens`]) when no intrinsics are given.
    pub dewarp: bool,
    /// RANSAC seed.
    pub seed: u64,
}

impl Default for LocateOptions {
    fn default() -> Self {
        LocateOptions {
            global_top_k: DEFAULT_GLOBAL_TOP_K,
            query_keypoints: DEFAULT_QUERY_KEYPOINTS,
            rotations: RotationSearch::Auto,
            rerank_all_views: true,
            scale_prior: true,
            rerank: RerankParams::default(),
            min_candidate_inliers: MIN_CANDIDATE_INLIERS,
            min_confirming_tiles: MIN_CONFIRMING_TILES,
            fix: FixParams {
                pnp: crate::geometry::pnp::PnpParams {
                    min_inliers: MIN_POSE_INLIERS,
                    ..Default::default()
                },
                ..FixParams::default()
            },
            yaw_first: true,
            footprint_level_first: true,
            cover_photo: true,
            nadir_prior: true,
            pose_prior: true,
            height_veto: true,
            rerank_prior: RerankPrior::Confirmation,
            intrinsics: None,
            distortion: None,
            dewarp: true,
            seed: 0x5EED_0001,
        }
    }
}

/// A pipeline stage, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Decoding the photo and reading its metadata.
    Decode,
    /// Network passes over the query views (global descriptor + keypoints).
    Features,
    /// Global retrieval.
    Global,
    /// Reranking of the retrieved tiles.
    Rerank,
    /// Pooled PnP.
    Pnp,
}

/// Progress of one stage: `done` of `total` units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Progress {
    /// The stage.
    pub stage: Stage,
    /// Units done.
    pub done: usize,
    /// Units in the stage.
    pub total: usize,
    /// Milliseconds since the run started.
    pub elapsed_ms: f64,
}

/// The caller's clock and progress sink.
pub trait Observer {
    /// Milliseconds on a monotonic clock (any origin).
    fn now_ms(&mut self) -> f64;
    /// Receives progress; an `Err` cancels the run with that error.
    fn progress(&mut self, _progress: Progress) -> Result<()> {
        Ok(())
    }
}

/// An observer with no clock (timings read 0) and no progress.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Observer for Silent {
    fn now_ms(&mut self) -> f64 {
        0.0
    }
}

/// Time spent per stage, milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageTimings {
    /// Photo decoding.
    pub decode: f64,
    /// Network passes.
    pub features: f64,
    /// Global retrieval.
    pub global: f64,
    /// Reranking.
    pub rerank: f64,
    /// PnP and the fix.
    pub pnp: f64,
    /// End to end.
    pub total: f64,
}

/// One of the global top-K.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GlobalHit {
    /// Tile id in the bundle.
    pub tile_id: usize,
    /// Rank, 0 = nearest.
    pub rank: usize,
    /// Descriptor distance.
    pub distance: f32,
}

/// One of the reranked top-N.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TopCandidate {
    /// Tile id in the bundle.
    pub tile_id: usize,
    /// Tile name.
    pub name: String,
    /// Rank after reranking, 0 = best.
    pub rank: usize,
    /// Rank in the global retrieval.
    pub global_rank: usize,
    /// F_dist (S-frame pixels) or F_num.
    pub score: f64,
    /// RANSAC inliers.
    pub inliers: usize,
    /// Matches after the ADF.
    pub matches: usize,
    /// Rotation of the view that matched, degrees.
    pub rotation_deg: f64,
}

/// The pooled pose of one place among the reranked top-N (tiles within
/// [`POOL_RADIUS_M`] of the place's best-ranked supported tile).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PlaceReport {
    /// Name of the place's best-ranked supported tile.
    pub anchor: String,
    /// Whether this place's pose passed every trust check.
    pub localized: bool,
    /// PnP inliers of the place's pose.
    pub inliers: usize,
    /// Camera centre, WGS84 `[lat, lon]` degrees, when this place's pose
    /// was trusted (a place in a local metric frame has none).
    pub centre: Option<[f64; 2]>,
    /// Why the pose was not trusted.
    pub reason: Option<String>,
}

/// A reranked tile whose RANSAC inliers mostly contradict the fix's pose.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RivalReport {
    /// Tile name.
    pub name: String,
    /// Its RANSAC inliers.
    pub inliers: usize,
    /// How many of them the pose reprojects within its PnP threshold.
    pub agreeing: usize,
}

/// A query view as used.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ViewReport {
    /// Rotation, degrees.
    pub rotation_deg: f64,
    /// Network pixels per photo pixel.
    pub scale: f64,
    /// Keypoints kept.
    pub keypoints: usize,
}

/// The photo's own GNSS position, when its EXIF has one.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PhotoGps {
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// EXIF altitude, metres.
    pub alt_m: Option<f64>,
}

/// Outcome of one run ("not localized" is an outcome, not an error).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LocateStatus {
    /// A trusted pose.
    Localized,
    /// No trustworthy position.
    NotLocalized,
}

/// Everything [`Localizer::locate`] found, serializable as the CLI's and the
/// worker's JSON.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LocateReport {
    /// Outcome.
    pub status: LocateStatus,
    /// Plain-language reason when not localized.
    pub reason: Option<String>,
    /// Camera centre latitude, WGS84 degrees.
    pub lat: Option<f64>,
    /// Camera centre longitude, WGS84 degrees.
    pub lon: Option<f64>,
    /// Camera centre in the top tile's CRS (UTM easting/northing, or the
    /// metres of a local frame, where `lat`/`lon` are absent).
    pub position_crs: Option<CrsPosition>,
    /// World → camera rotation in the ground frame's east/north/up axes
    /// (rows: camera x right, y down, z forward).
    pub rotation_w2c: Option<[[f64; 3]; 3]>,
    /// Camera height above the ground plane, metres.
    pub height_m: Option<f64>,
    /// Azimuth of the image's up direction, degrees clockwise from north.
    pub heading_deg: Option<f64>,
    /// Optical axis from nadir, degrees.
    pub tilt_deg: Option<f64>,
    /// The pose model: `nadir` (vertical known, 4 DoF) or `general` (6 DoF).
    pub pose_model: &'static str,
    /// PnP inliers.
    pub inliers: usize,
    /// Pooled correspondences.
    pub correspondences: usize,
    /// RMS reprojection error of the inliers, photo pixels.
    pub rmse_px: Option<f64>,
    /// East/north position covariance, m² ([`crate::pipeline::position::Fix::covariance_en_m2`]:
    /// pixel noise, or its jackknife over photo regions where larger, plus a
    /// floor of one reference pixel per axis).
    pub covariance_m2: Option<[[f64; 2]; 2]>,
    /// Ground footprint corners `[lat, lon]` (TL, TR, BR, BL of the photo).
    pub footprint: Option<Vec<[f64; 2]>>,
    /// When not localized but one tile had support: its centre `[lat, lon]`
    /// (a coarse hint, not a fix).
    pub approximate: Option<[f64; 2]>,
    /// Reranked top-N.
    pub top5: Vec<TopCandidate>,
    /// The pooled pose of each place among the top-N, in rank order.
    pub places: Vec<PlaceReport>,
    /// The reranked tile with the most RANSAC inliers that mostly disagree
    /// with the fix's pose (localized fixes only).
    pub rival: Option<RivalReport>,
    /// Reranked tiles that confirm the pose of the reported place on their
    /// own (see [`MIN_CONFIRMING_TILES`]); 0 when that place had no pose.
    pub confirming_tiles: usize,
    /// Global top-K.
    pub global_top50: Vec<GlobalHit>,
    /// EXIF GNSS of the photo.
    pub photo_gps: Option<PhotoGps>,
    /// Horizontal distance between the fix and the photo's GNSS, metres.
    pub gps_error_m: Option<f64>,
    /// The query views.
    pub views: Vec<ViewReport>,
    /// Intrinsics used, photo pixels (ideal pixels when `distortion` is set).
    pub camera: Camera,
    /// Where the focal length came from.
    pub intrinsics: IntrinsicsSource,
    /// The lens distortion the views were dewarped by, if any.
    pub distortion: Option<Distortion>,
    /// What of the photo's calibration metadata was used or ignored, and why.
    pub notes: Vec<String>,
    /// Ground metres per photo pixel from the scale prior, when used.
    pub photo_gsd_m: Option<f64>,
    /// Per-stage timings, milliseconds.
    pub timings_ms: StageTimings,
}

/// The network and a bundle, ready to localize photos.
///
/// Tiles are grouped into scale levels ([`SCALE_LEVEL_TOLERANCE`]). With a
/// scale prior the photo is brought to each level's GSD (one set of views
/// per level), and a tile is only compared with the views of its own level:
/// the descriptors are not scale-invariant, so a region cut at the side that
/// suits its flights (Brighton's DJI photos from 40 m up: 40 m tiles) and
/// another cut at 100 m each get a photo at their own scale.
#[derive(Clone, Debug)]
pub struct Localizer {
    extractor: Extractor,
    bundle: Bundle,
    georefs: Vec<TileGeoref>,
    levels: Vec<ScaleLevel>,
    tile_level: Vec<usize>,
}

/// How the photo is seen, derived once per photo: its camera, where the
/// intrinsics came from, and the scale prior (metres per photo pixel) when
/// used.
#[derive(Clone, Copy, Debug)]
struct PhotoGeometry {
    camera: Camera,
    intrinsics: IntrinsicsSource,
    lens: Option<Lens>,
    photo_gsd_m: Option<f64>,
}

/// Tiles that share one network GSD ([`SCALE_LEVEL_TOLERANCE`]).
#[derive(Clone, Debug)]
struct ScaleLevel {
    /// Median network GSD of the level's tiles, metres per network pixel.
    gsd_m: f64,
    /// Tile ids, ascending.
    tiles: Vec<usize>,
    /// Their global descriptors, row-major in the order of `tiles`.
    globals: Vec<f32>,
}

/// The scale levels of tiles with network GSDs `gsd` (metres per network
/// pixel, indexed by tile id): sorted finest first, a level holding every
/// tile within [`SCALE_LEVEL_TOLERANCE`] of its finest one. Returns the
/// levels' `(median GSD, tile ids)` and each tile's level.
fn scale_levels(gsd: &[f64]) -> (Vec<(f64, Vec<usize>)>, Vec<usize>) {
    let mut order: Vec<usize> = (0..gsd.len()).collect();
    order.sort_by(|&a, &b| gsd[a].total_cmp(&gsd[b]).then(a.cmp(&b)));
    let mut levels: Vec<(f64, Vec<usize>)> = Vec::new();
    let mut tile_level = vec![0; gsd.len()];
    let mut finest = f64::NAN;
    for id in order {
        if levels.is_empty() || gsd[id] > finest * (1.0 + SCALE_LEVEL_TOLERANCE) {
            finest = gsd[id];
            levels.push((0.0, Vec::new()));
        }
        let l = levels.len() - 1;
        levels[l].1.push(id);
        tile_level[id] = l;
    }
    for (g, tiles) in levels.iter_mut() {
        let mut v: Vec<f64> = tiles.iter().map(|&t| gsd[t]).collect();
        v.sort_by(f64::total_cmp);
        *g = v[v.len() / 2];
        tiles.sort_unstable();
    }
    (levels, tile_level)
}

struct Clock<'a> {
    obs: &'a mut dyn Observer,
    start: f64,
    last: f64,
}

impl Clock<'_> {
    fn lap(&mut self) -> f64 {
        let now = self.obs.now_ms();
        let d = now - self.last;
        self.last = now;
        d
    }
    fn report(&mut self, stage: Stage, done: usize, total: usize) -> Result<()> {
        let elapsed_ms = self.obs.now_ms() - self.start;
        self.obs.progress(Progress { stage, done, total, elapsed_ms })
    }
}

impl Localizer {
    /// Joins a model and a bundle made with it.
    ///
    /// Errors ([`Error::BadInput`]): a bundle made with another model, or
    /// without tiles.
    pub fn new(extractor: Extractor, bundle: Bundle) -> Result<Localizer> {
        bundle.check_model(&extractor.model().sha256)?;
        if bundle.is_empty() {
            return Err(Error::bad_input("region bundle", "it has no tiles"));
        }
        let m = extractor.model();
        if bundle.model().descriptor_dim != m.descriptor_dim
            || bundle.model().global_dim != m.global_dim
        {
            return Err(Error::bad_input(
                "region bundle",
                "its descriptor dimensions differ from the model's",
            ));
        }
        let georefs = bundle.georefs();
        // Retrieval needs only the bundle's index: the GSDs and global descriptors.
        let gsd: Vec<f64> = bundle.entries().iter().map(|e| e.network_gsd_m).collect();
        let (groups, tile_level) = scale_levels(&gsd);
        let mut levels: Vec<ScaleLevel> = groups
            .into_iter()
            .map(|(gsd_m, tiles)| ScaleLevel { gsd_m, tiles, globals: Vec::new() })
            .collect();
        // Tile ids ascend within a level, so rows land in the order of `tiles`.
        let g = m.global_dim;
        for (global, &l) in bundle.globals().chunks_exact(g).zip(&tile_level) {
            if let Some(level) = levels.get_mut(l) {
                level.globals.extend_from_slice(global);
            }
        }
        Ok(Localizer { extractor, bundle, georefs, levels, tile_level })
    }

    /// The network GSDs of the bundle's scale levels, finest first, metres
    /// per network pixel (see [`Localizer`]).
    pub fn scale_levels_m(&self) -> Vec<f64> {
        self.levels.iter().map(|l| l.gsd_m).collect()
    }

    /// The name of tile `id` (empty for an id the bundle does not have).
    fn tile_name(&self, id: usize) -> String {
        self.georefs.get(id).map(|g| g.name.clone()).unwrap_or_default()
    }

    /// The bundle.
    pub fn bundle(&self) -> &Bundle {
        &self.bundle
    }

    /// The feature extractor.
    pub fn extractor(&self) -> &Extractor {
        &self.extractor
    }

    /// Localizes the photo in `bytes` (JPEG or PNG, checked against `limits`).
    ///
    /// Errors: undecodable or over-limit photos ([`crate::imagery::photo::decode_photo`]),
    /// a cancel from `observer`, internal failures. A photo that cannot be
    /// placed is `Ok` with [`LocateStatus::NotLocalized`].
    pub fn locate(
        &self,
        bytes: &[u8],
        limits: &Limits,
        opts: &LocateOptions,
        observer: &mut dyn Observer,
    ) -> Result<LocateReport> {
        let start = observer.now_ms();
        let mut clock = Clock { obs: observer, start, last: start };
        clock.report(Stage::Decode, 0, 1)?;
        let photo = decode_photo(bytes, limits)?;
        let decode = clock.lap();
        let mut report = self.locate_photo_with(&photo, opts, &mut clock)?;
        report.timings_ms.decode = decode;
        report.timings_ms.total = clock.obs.now_ms() - start;
        Ok(report)
    }

    /// [`Localizer::locate`] for an already decoded photo (timings from `observer`; decode 0).
    pub fn locate_photo(
        &self,
        photo: &Photo,
        opts: &LocateOptions,
        observer: &mut dyn Observer,
    ) -> Result<LocateReport> {
        let start = observer.now_ms();
        let mut clock = Clock { obs: observer, start, last: start };
        let mut report = self.locate_photo_with(photo, opts, &mut clock)?;
        report.timings_ms.total = clock.obs.now_ms() - start;
        Ok(report)
    }

    /// The cheapest views first, more only when they give no trusted fix:
    /// with a yaw prior and [`LocateOptions::yaw_first`], the recorded yaw's
    /// view before both; with [`LocateOptions::footprint_level_first`], the
    /// scale level that fits the photo's footprint before every level.
    fn locate_photo_with(
        &self,
        photo: &Photo,
        opts: &LocateOptions,
        clock: &mut Clock,
    ) -> Result<LocateReport> {
        let all = rotations(photo, opts.rotations);
        let prior = opts.rotations == RotationSearch::Auto && yaw_deg(photo).is_some();
        let rotation_tries = if opts.yaw_first && prior && all.len() > 1 {
            vec![1, all.len()]
        } else {
            vec![all.len()]
        };
        let (camera, intrinsics, lens, notes) = Self::camera_of(photo, opts)?;
        let photo_gsd_m = if opts.scale_prior { scale_prior_m(photo, &camera) } else { None };
        let geometry = PhotoGeometry { camera, intrinsics, lens, photo_gsd_m };
        let every: Vec<usize> = (0..self.levels.len()).collect();
        let level_tries = match self.footprint_level(photo, photo_gsd_m) {
            Some(best) if opts.footprint_level_first && self.levels.len() > 1 => {
                vec![vec![best], every]
            }
            _ => vec![every],
        };
        let mut tries = Vec::new();
        for (li, levels) in level_tries.iter().enumerate() {
            for &n in &rotation_tries {
                // Past the first level set, only with every rotation.
                if li == 0 || n == all.len() {
                    tries.push((levels.as_slice(), n));
                }
            }
        }
        let mut views = Vec::new();
        let mut spent = StageTimings::default();
        let mut report = None;
        for (levels, n) in tries {
            let mut r =
                self.locate_views(photo, opts, &geometry, clock, &all[..n], levels, &mut views)?;
            let t = &mut r.timings_ms;
            spent.features += t.features;
            spent.global += t.global;
            spent.rerank += t.rerank;
            spent.pnp += t.pnp;
            (t.features, t.global, t.rerank, t.pnp) =
                (spent.features, spent.global, spent.rerank, spent.pnp);
            r.notes.extend(notes.iter().cloned());
            let done = r.status == LocateStatus::Localized;
            report = Some(r);
            if done {
                break;
            }
        }
        report.ok_or_else(|| Error::internal("locate", "no views were tried"))
    }

    /// The photo's camera and lens: the given intrinsics (and distortion),
    /// else the DJI `DewarpData` calibration where [`dji_lens`] accepts it,
    /// else the EXIF estimate; with a note for each calibration or EXIF focal
    /// length that was ignored.
    fn camera_of(
        photo: &Photo,
        opts: &LocateOptions,
    ) -> Result<(Camera, IntrinsicsSource, Option<Lens>, Vec<String>)> {
        let md = &photo.metadata;
        let (w, h) = photo.image.dimensions();
        match (opts.intrinsics, opts.distortion) {
            (Some([fx, fy, cx, cy]), distortion) => {
                let camera = Camera::new(w, h, fx, fy, cx, cy).context("given intrinsics")?;
                let lens = distortion
                    .filter(|d| !d.is_identity())
                    .map(|d| Lens::new(camera, d))
                    .transpose()
                    .context("given distortion")?;
                Ok((camera, IntrinsicsSource::Given, lens, Vec::new()))
            }
            (None, Some(_)) => Err(Error::bad_input(
                "given distortion",
                "distortion coefficients belong to a calibrated K: give the intrinsics too",
            )),
            (None, None) => {
                let (focal, f35, model) =
                    (md.focal_length_mm, md.focal_35mm_mm, md.model.as_deref());
                let (exif, source) = Camera::from_exif(w, h, focal, f35, model)?;
                let mut notes = Camera::implausible_exif_focal(w, h, focal, f35, model);
                if !opts.dewarp {
                    return Ok((exif, source, None, notes));
                }
                match dji_lens(md, &exif, source) {
                    Ok(Some(lens)) => {
                        Ok((lens.camera, IntrinsicsSource::DjiDewarpData, Some(lens), notes))
                    }
                    Ok(None) => Ok((exif, source, None, notes)),
                    Err(why) => {
                        notes.push(why);
                        Ok((exif, source, None, notes))
                    }
                }
            }
        }
    }

    /// The scale level whose tile side is nearest (by ratio) the photo's
    /// footprint √(width · height) on the ground, from the scale prior
    /// `photo_gsd_m` (metres per photo pixel); `None` without one.
    fn footprint_level(&self, photo: &Photo, photo_gsd_m: Option<f64>) -> Option<usize> {
        let g = photo_gsd_m?;
        let (w, h) = photo.image.dimensions();
        let footprint_m = g * (f64::from(w) * f64::from(h)).sqrt();
        let input_px = f64::from(self.extractor.input_size().0);
        let misfit = |l: &ScaleLevel| (l.gsd_m * input_px / footprint_m).ln().abs();
        let mut best: Option<(usize, f64)> = None;
        for (i, l) in self.levels.iter().enumerate() {
            let m = misfit(l);
            if best.is_none_or(|(_, b)| m < b) {
                best = Some((i, m));
            }
        }
        best.map(|(i, _)| i)
    }

    /// The pipeline over the views of `rotations` at the scale levels
    /// `active` (tiles of other levels take no part); `views` caches, per
    /// view set, the views already computed for a prefix of `rotations`.
    #[allow(clippy::too_many_arguments)]
    fn locate_views(
        &self,
        photo: &Photo,
        opts: &LocateOptions,
        geometry: &PhotoGeometry,
        clock: &mut Clock,
        rotations: &[f64],
        active: &[usize],
        views: &mut Vec<Vec<(View, ImageFeatures)>>,
    ) -> Result<LocateReport> {
        let md = &photo.metadata;
        let (w, h) = photo.image.dimensions();
        let PhotoGeometry { camera, intrinsics, lens, photo_gsd_m } = *geometry;
        let input = self.extractor.input_size();
        // One view set per scale level with a prior; without one the photo's short side
        // fills the input whatever the level, so every level shares one set.
        let set_scales: Vec<f64> = match photo_gsd_m {
            Some(g) => self.levels.iter().map(|l| g / l.gsd_m).collect(),
            None => vec![f64::from(input.0.min(input.1)) / f64::from(w.min(h))],
        };
        let set_of = |level: usize| if set_scales.len() > 1 { level } else { 0 };
        let mut sets: Vec<usize> = active.iter().map(|&l| set_of(l)).collect();
        sets.dedup();
        views.resize_with(set_scales.len(), Vec::new);
        let total = set_scales.len() * rotations.len();
        for (si, (&scale, set)) in set_scales.iter().zip(views.iter_mut()).enumerate() {
            if !sets.contains(&si) {
                continue;
            }
            set.truncate(rotations.len());
            if set.len() < rotations.len() {
                let shrunk = ShrunkPhoto::new(&photo.image, scale);
                for (i, &rot) in rotations.iter().enumerate().skip(set.len()) {
                    clock.report(Stage::Features, si * rotations.len() + i, total)?;
                    let view = View::new((w, h), input, scale, rot)?.with_lens(lens)?;
                    // Without a scale prior the photo's short side fills the input and
                    // its central square is seen, as in the paper (spec §6.2).
                    let f = if opts.cover_photo && photo_gsd_m.is_some() {
                        self.extractor.describe_covering(&shrunk, &view, opts.query_keypoints)?
                    } else {
                        self.extractor.describe_view(&shrunk, &view, opts.query_keypoints)?
                    };
                    set.push((view, f));
                }
            }
        }
        let views = &views[..];
        // Flat view index (as in `Retrieved::view` and the report) of view `r` of set `si`.
        let flat = |si: usize, r: usize| si * rotations.len() + r;
        let t_features = clock.lap();

        clock.report(Stage::Global, 0, 1)?;
        let k = opts.global_top_k.max(1);
        let set_globals: Vec<Vec<Vec<f32>>> =
            views.iter().map(|set| set.iter().map(|(_, f)| f.global.clone()).collect()).collect();
        let mut hits = Vec::new();
        for &li in active {
            let level =
                self.levels.get(li).ok_or_else(|| Error::internal("global", "no such level"))?;
            let si = set_of(li);
            let globals =
                set_globals.get(si).ok_or_else(|| Error::internal("global", "no view set"))?;
            for mut hit in top_k(globals, &level.globals, self.extractor.model().global_dim, k)? {
                hit.tile = *level
                    .tiles
                    .get(hit.tile)
                    .ok_or_else(|| Error::internal("global", "tile id out of range"))?;
                hit.view = flat(si, hit.view);
                hits.push(hit);
            }
        }
        hits.sort_by(|a, b| a.distance.total_cmp(&b.distance).then(a.tile.cmp(&b.tile)));
        hits.truncate(k);
        let t_global = clock.lap();

        // The pose prior: the recorded height and yaw axis restrict the PnP, and
        // (`opts.rerank_prior`) the tiles' RANSAC (see `score_candidate_with_prior`).
        let recorded = relative_altitude_m(photo);
        let height_range = recorded.filter(|_| opts.pose_prior).map(plausible_heights_m);
        let heading_axis = yaw_deg(photo)
            .filter(|_| opts.pose_prior && opts.rotations == RotationSearch::Auto)
            .map(|y| (y, HEADING_PRIOR_TOLERANCE_DEG));
        let rerank_prior = opts.rerank_prior != RerankPrior::Off;
        // A camera at height h sees the ground at alt/h of the recorded scale.
        let scale_ratios = match (recorded, height_range) {
            (Some(alt), Some([lo, hi])) if rerank_prior && photo_gsd_m.is_some() => {
                Some([alt / hi, if lo > 0.0 { alt / lo } else { f64::INFINITY }])
            }
            _ => None,
        };
        let turn_tolerance = heading_axis.filter(|_| rerank_prior).map(|(_, tol)| tol);
        // The prior on a view (scale, turn) → tile transform; `None` when it has no part.
        let prior_for = |view_scale: f64, rotation_deg: f64, tile_size: (u32, u32)| {
            let per_tile_px = (f64::from(input.0) / f64::from(tile_size.0.max(1))
                * (f64::from(input.1) / f64::from(tile_size.1.max(1))))
            .sqrt();
            let p = TransformPrior {
                scale: scale_ratios.map(|r| (view_scale / per_tile_px, r)),
                rotation_deg: turn_tolerance.map(|tol| (rotation_deg, tol)),
            };
            (p.scale.is_some() || p.rotation_deg.is_some()).then_some(p)
        };
        // One tile against one view, `unsupported` below the tile inlier bar.
        let score = |q: &Features,
                     tile: &Features,
                     tile_id: usize,
                     rank: usize,
                     prior: Option<&TransformPrior>| {
            let c = score_candidate_with_prior(q, tile, tile_id, rank, &opts.rerank, prior)
                .with_context(|| format!("tile {}", self.tile_name(tile_id)))?;
            Ok::<_, Error>(if c.inliers.len() < opts.min_candidate_inliers {
                unsupported(c, opts.rerank.score)
            } else {
                c
            })
        };

        let queries = views
            .iter()
            .map(|set| {
                set.iter()
                    .map(|(view, f)| {
                        let descriptors =
                            DescriptorSet::new(&f.keypoints.descriptors, f.keypoints.dim)?;
                        let q = Features {
                            keypoints: &f.keypoints.positions,
                            descriptors,
                            image_size: (w, h),
                        };
                        Ok((view.rotation_deg, q))
                    })
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        let mut ranked: Vec<(RankedCandidate, f64)> = Vec::with_capacity(hits.len());
        // tile → (view set, view, global rank) of the view that ranked it.
        let mut best_view: std::collections::HashMap<usize, (usize, usize, usize)> =
            std::collections::HashMap::new();
        for (rank, hit) in hits.iter().enumerate() {
            clock.report(Stage::Rerank, rank, hits.len())?;
            let si = set_of(self.level_of(hit.tile)?);
            let set = queries.get(si).ok_or_else(|| Error::internal("rerank", "no view set"))?;
            let held = self.tile_features(hit.tile)?;
            let tile_features = self.rerank_view(&held, hit.tile)?;
            let view_scale = set_scales.get(si).copied().unwrap_or(0.0);
            let mut best: Option<(RankedCandidate, f64, usize)> = None;
            for (r, (rotation_deg, q)) in set.iter().enumerate() {
                if !opts.rerank_all_views && flat(si, r) != hit.view {
                    continue;
                }
                let prior = prior_for(view_scale, *rotation_deg, tile_features.image_size)
                    .filter(|_| opts.rerank_prior == RerankPrior::Selection);
                let c = score(q, &tile_features, hit.tile, rank, prior.as_ref())?;
                if best.as_ref().is_none_or(|(b, ..)| better(&c, b, opts.rerank.score)) {
                    best = Some((c, *rotation_deg, r));
                }
            }
            if let Some((b, rotation_deg, r)) = best {
                best_view.insert(hit.tile, (si, r, rank));
                ranked.push((b, rotation_deg));
            }
        }
        clock.report(Stage::Rerank, hits.len(), hits.len())?;
        // A tile's best consensus among the transforms the priors admit, from the
        // view that ranked it (`None` without priors); computed only for a fix that
        // the free consensus leaves short of confirmations.
        let constrained = |tile_id: usize| -> Result<Option<RankedCandidate>> {
            let Some(&(si, r, rank)) = best_view.get(&tile_id) else { return Ok(None) };
            let Some((rotation_deg, q)) = queries.get(si).and_then(|set| set.get(r)) else {
                return Ok(None);
            };
            let held = self.tile_features(tile_id)?;
            let tile_features = self.rerank_view(&held, tile_id)?;
            let view_scale = set_scales.get(si).copied().unwrap_or(0.0);
            match prior_for(view_scale, *rotation_deg, tile_features.image_size) {
                Some(p) => score(q, &tile_features, tile_id, rank, Some(&p)).map(Some),
                None => Ok(None),
            }
        };
        ranked.sort_by(|a, b| opts.rerank.score.best_first(a.0.score, b.0.score));
        let t_rerank = clock.lap();

        clock.report(Stage::Pnp, 0, 1)?;
        let base_params = FixParams {
            prior: NadirPrior { height_range_m: height_range, heading_axis_deg: heading_axis },
            nadir: opts.nadir_prior && is_nadir(photo),
            image_corners_px: lens.as_ref().and_then(Lens::ideal_corners),
            ..opts.fix.clone()
        };
        // A level's pixel thresholds and duplicate radius follow its own scale.
        let params_for = |candidates: &[RankedCandidate]| -> Result<FixParams> {
            let (scale, gsd_m) = self.coarsest_level(candidates, &set_scales, set_of)?;
            Ok(FixParams {
                photo_px_per_feature_px: Some(1.0 / scale),
                merge_radius_m: opts
                    .fix
                    .merge_radius_m
                    .or(Some(DUPLICATE_RADIUS_CELLS * TEST_STRIDE * gsd_m)),
                ..base_params.clone()
            })
        };
        let top: Vec<RankedCandidate> =
            ranked.iter().take(opts.fix.candidates).map(|(c, _)| c.clone()).collect();
        // One pooled PnP per place among the top-N (tiles within POOL_RADIUS_M of the
        // place's best-ranked supported tile): a multi-region bundle can put a tile of
        // another region first on a handful of chance inliers. The place whose pose is
        // trusted with the most inliers wins; with none trusted, the top-1 place's answer.
        let mut fix: Option<(Fix, Option<RivalReport>, usize)> = None;
        let mut places = Vec::new();
        let mut confirmers: std::collections::HashMap<usize, RankedCandidate> =
            std::collections::HashMap::new();
        for anchor in self.place_anchors(&top)? {
            let candidates = self.pooled_around(top.clone(), anchor)?;
            let mut f =
                position_fix(&candidates, &self.georefs, &camera, &params_for(&candidates)?)?;
            check_height(&mut f, recorded.filter(|_| opts.height_veto));
            check_heading(&mut f, heading_axis);
            let (rival, mut confirming) =
                self.support_for(&f, &ranked, &confirmers, &camera, opts.min_candidate_inliers)?;
            let short = f.status == FixStatus::Localized && confirming < opts.min_confirming_tiles;
            if short && opts.pose_prior && opts.rerank_prior == RerankPrior::Confirmation {
                for (c, _) in &ranked {
                    if self.same_place(anchor, c.tile)? && !confirmers.contains_key(&c.tile) {
                        if let Some(k) = constrained(c.tile)? {
                            confirmers.insert(c.tile, k);
                        }
                    }
                }
                confirming = self
                    .support_for(&f, &ranked, &confirmers, &camera, opts.min_candidate_inliers)?
                    .1;
            }
            check_confirmation(&mut f, confirming, opts.min_confirming_tiles);
            places.push(PlaceReport {
                anchor: self.tile_name(anchor),
                localized: f.status == FixStatus::Localized,
                inliers: f.inliers,
                centre: match (f.status, f.lat_deg, f.lon_deg) {
                    (FixStatus::Localized, Some(a), Some(b)) => Some([a, b]),
                    _ => None,
                },
                reason: f.reason.clone(),
            });
            let wins = match &fix {
                None => true,
                Some((b, ..)) => {
                    f.status == FixStatus::Localized
                        && (b.status != FixStatus::Localized || f.inliers > b.inliers)
                }
            };
            if wins {
                fix = Some((f, rival, confirming));
            }
        }
        let (fix, rival, confirming_tiles) = match fix {
            Some(f) => f,
            None => (position_fix(&top, &self.georefs, &camera, &params_for(&top)?)?, None, 0),
        };
        let t_pnp = clock.lap();

        let photo_gps =
            md.gps.map(|g| PhotoGps { lat: g.lat_deg, lon: g.lon_deg, alt_m: g.altitude_m });
        let localized = fix.status == FixStatus::Localized;
        let (lat, lon) = if localized { (fix.lat_deg, fix.lon_deg) } else { (None, None) };
        let gps_error_m = match (lat, lon, photo_gps) {
            (Some(a), Some(b), Some(g)) => horizontal_distance_m(
                LatLon { lat_deg: a, lon_deg: b },
                LatLon { lat_deg: g.lat, lon_deg: g.lon },
            ),
            _ => None,
        };
        let approximate = match (fix.status, fix.lat_deg, fix.lon_deg) {
            (FixStatus::Fallback, Some(a), Some(b)) => Some([a, b]),
            _ => None,
        };
        let top5 = ranked
            .iter()
            .take(opts.fix.candidates)
            .enumerate()
            .map(|(rank, (c, rot))| TopCandidate {
                tile_id: c.tile,
                name: self.tile_name(c.tile),
                rank,
                global_rank: c.global_rank,
                score: c.score,
                inliers: c.inliers.len(),
                matches: c.matches,
                rotation_deg: *rot,
            })
            .collect();
        Ok(LocateReport {
            status: if localized { LocateStatus::Localized } else { LocateStatus::NotLocalized },
            reason: if localized { None } else { fix.reason.clone() },
            lat,
            lon,
            position_crs: fix.position_crs.filter(|_| localized),
            rotation_w2c: fix.rotation_w2c.filter(|_| localized),
            height_m: fix.height_m.filter(|_| localized),
            heading_deg: fix.heading_deg.filter(|_| localized),
            tilt_deg: fix.tilt_deg.filter(|_| localized),
            pose_model: if base_params.nadir { "nadir" } else { "general" },
            inliers: fix.inliers,
            correspondences: fix.correspondences,
            rmse_px: fix.rmse_px,
            covariance_m2: fix.covariance_en_m2.filter(|_| localized),
            footprint: fix.footprint_latlon.clone().filter(|_| localized),
            approximate,
            top5,
            places,
            rival,
            confirming_tiles,
            global_top50: hits
                .iter()
                .enumerate()
                .map(|(rank, h)| GlobalHit { tile_id: h.tile, rank, distance: h.distance })
                .collect(),
            photo_gps,
            gps_error_m,
            views: sets
                .iter()
                .filter_map(|&si| views.get(si))
                .flat_map(|set| set.iter().take(rotations.len()))
                .map(|(v, f)| ViewReport {
                    rotation_deg: v.rotation_deg,
                    scale: v.scale,
                    keypoints: f.keypoints.len(),
                })
                .collect(),
            camera,
            intrinsics,
            distortion: lens.map(|l| l.distortion),
            notes: Vec::new(),
            photo_gsd_m,
            timings_ms: StageTimings {
                decode: 0.0,
                features: t_features,
                global: t_global,
                rerank: t_rerank,
                pnp: t_pnp,
                total: 0.0,
            },
        })
    }
}

impl Localizer {
    /// Tile `id`'s keypoints and descriptors for the rerank: the only place
    /// the rerank reads a tile's local features, from the bundle's cache or
    /// its features block ([`Bundle::features`]). The caller holds the `Arc`
    /// while it reranks the tile and borrows [`Features`] from it
    /// ([`Localizer::rerank_view`]).
    fn tile_features(&self, id: usize) -> Result<Arc<TileFeatures>> {
        self.bundle.features(id)
    }

    /// `tile`'s features (of tile `id`) as the rerank sees them.
    fn rerank_view<'a>(&self, tile: &'a TileFeatures, id: usize) -> Result<Features<'a>> {
        let g = self
            .georefs
            .get(id)
            .ok_or_else(|| Error::internal("rerank", "tile id out of range"))?;
        Ok(Features {
            keypoints: &tile.keypoints,
            descriptors: DescriptorSet::new(
                &tile.descriptors,
                self.extractor.model().descriptor_dim,
            )?,
            image_size: (g.width, g.height),
        })
    }

    /// Whether tile `b` lies within [`POOL_RADIUS_M`] of tile `a` (tiles of
    /// frames that cannot be compared are not).
    fn same_place(&self, a: usize, b: usize) -> Result<bool> {
        Ok(self.tile_distance_m(a, b)?.is_some_and(|d| d <= POOL_RADIUS_M))
    }

    /// The scale level of tile `id`.
    fn level_of(&self, id: usize) -> Result<usize> {
        self.tile_level
            .get(id)
            .copied()
            .ok_or_else(|| Error::internal("scale level", "tile id out of range"))
    }

    /// `(view scale, level GSD in metres)` of the coarsest scale level among
    /// the `candidates` with inliers (all of them when none has any): the
    /// pose's pixel thresholds must admit the coarsest keypoints it pools.
    /// `set_scales[set_of(level)]` is a level's view scale (network pixels
    /// per photo pixel).
    fn coarsest_level(
        &self,
        candidates: &[RankedCandidate],
        set_scales: &[f64],
        set_of: impl Fn(usize) -> usize,
    ) -> Result<(f64, f64)> {
        let supported: Vec<&RankedCandidate> =
            candidates.iter().filter(|c| !c.inliers.is_empty()).collect();
        let pool: Vec<&RankedCandidate> =
            if supported.is_empty() { candidates.iter().collect() } else { supported };
        let mut best: Option<(f64, f64)> = None;
        for c in pool {
            let l = self.level_of(c.tile)?;
            let gsd = self.levels.get(l).map(|x| x.gsd_m);
            let scale = set_scales.get(set_of(l)).copied();
            if let (Some(g), Some(s)) = (gsd, scale) {
                if best.is_none_or(|(_, bg)| g > bg) {
                    best = Some((s, g));
                }
            }
        }
        match best {
            Some(b) => Ok(b),
            None => {
                let l = self.levels.last().ok_or_else(|| Error::internal("scale level", "none"))?;
                let s =
                    set_scales.last().ok_or_else(|| Error::internal("scale level", "no view"))?;
                Ok((*s, l.gsd_m))
            }
        }
    }

    /// The best-ranked supported tile of each place among `top`, in rank
    /// order: a supported tile more than [`POOL_RADIUS_M`] from every
    /// earlier anchor (or not comparable with it) starts a new place.
    fn place_anchors(&self, top: &[RankedCandidate]) -> Result<Vec<usize>> {
        let mut anchors: Vec<usize> = Vec::new();
        for c in top.iter().filter(|c| !c.inliers.is_empty()) {
            let mut near = false;
            for &a in &anchors {
                if self.same_place(a, c.tile)? {
                    near = true;
                    break;
                }
            }
            if !near {
                anchors.push(c.tile);
            }
        }
        Ok(anchors)
    }

    /// Checks `fix`'s pose against every reranked candidate with support:
    /// the number of tiles that confirm it — the pose reprojects at least
    /// `min_agreeing` of the tile's RANSAC inliers and at least half of them
    /// ([`Fix::agreeing_inliers`]), or, failing that, does so for the tile's
    /// consensus under the priors in `confirmers` ([`RerankPrior`]) — and the
    /// strongest rival, the tile with the most (free) RANSAC inliers of which
    /// fewer than half agree (evidence for another place or orientation). A
    /// fix without a pose has neither.
    fn support_for(
        &self,
        fix: &Fix,
        ranked: &[(RankedCandidate, f64)],
        confirmers: &std::collections::HashMap<usize, RankedCandidate>,
        camera: &Camera,
        min_agreeing: usize,
    ) -> Result<(Option<RivalReport>, usize)> {
        if fix.solved.is_none() {
            return Ok((None, 0));
        }
        let mut rival: Option<RivalReport> = None;
        let mut confirming = 0;
        // (agreeing, mostly): the pose reprojects `agreeing` of `k`'s inliers, at least half.
        let agreement = |k: &RankedCandidate| -> Result<(usize, bool)> {
            let agreeing = fix.agreeing_inliers(k, &self.georefs, camera)?.unwrap_or(0);
            Ok((agreeing, !k.inliers.is_empty() && 2 * agreeing >= k.inliers.len()))
        };
        for (c, _) in ranked {
            let (agreeing, mostly) = agreement(c)?;
            let mut confirms = mostly && agreeing >= min_agreeing;
            if let Some(k) = confirmers.get(&c.tile).filter(|_| !confirms) {
                let (a, m) = agreement(k)?;
                confirms = m && a >= min_agreeing;
            }
            confirming += usize::from(confirms);
            if c.inliers.is_empty() {
                continue;
            }
            let stronger = rival.as_ref().is_none_or(|r| c.inliers.len() > r.inliers);
            if !mostly && stronger {
                rival = Some(RivalReport {
                    name: self.tile_name(c.tile),
                    inliers: c.inliers.len(),
                    agreeing,
                });
            }
        }
        Ok((rival, confirming))
    }

    /// `top` with the inliers of every candidate whose tile lies more than
    /// [`POOL_RADIUS_M`] from tile `anchor` dropped: one photo shows one
    /// place, and tiles of another region cannot even be expressed in the
    /// pose's local frame.
    fn pooled_around(
        &self,
        mut top: Vec<RankedCandidate>,
        anchor: usize,
    ) -> Result<Vec<RankedCandidate>> {
        for c in top.iter_mut() {
            let near = self.same_place(anchor, c.tile)?;
            if !near {
                c.inliers.clear();
                c.transform = None;
            }
        }
        Ok(top)
    }

    /// Distance in metres between the centres of tiles `a` and `b`: planar
    /// UTM metres for geographic tiles, CRS metres for two tiles of the same
    /// local-metric region; `None` when no distance exists (a local frame
    /// against anything outside its own region).
    fn tile_distance_m(&self, a: usize, b: usize) -> Result<Option<f64>> {
        let tile = |id: usize| {
            self.bundle.entry(id).ok_or_else(|| Error::internal("pool", "tile id out of range"))
        };
        let (ta, tb) = (tile(a)?, tile(b)?);
        let (ga, gb) = (&ta.georef, &tb.georef);
        match (ga.transform.crs, gb.transform.crs) {
            (Crs::LocalMetric, Crs::LocalMetric) if ta.region == tb.region => {
                let (pa, pb) = (
                    ga.transform.pixel_to_crs(ga.centre_pixel()),
                    gb.transform.pixel_to_crs(gb.centre_pixel()),
                );
                Ok(Some(libm::hypot(pa[0] - pb[0], pa[1] - pb[1])))
            }
            (Crs::LocalMetric, _) | (_, Crs::LocalMetric) => Ok(None),
            _ => Ok(horizontal_distance_m(ga.centre_latlon()?, gb.centre_latlon()?)),
        }
    }
}

/// Camera heights, `[lowest, highest]` metres above the ground, that agree
/// with a recorded height above take-off `alt_m`: within
/// [`MAX_HEIGHT_DISAGREEMENT`] of it (at least [`MIN_HEIGHT_TOLERANCE_M`]).
pub fn plausible_heights_m(alt_m: f64) -> [f64; 2] {
    let tol = (MAX_HEIGHT_DISAGREEMENT * alt_m).max(MIN_HEIGHT_TOLERANCE_M);
    [(alt_m - tol).max(0.0), alt_m + tol]
}

/// Demotes a localized `fix` whose height is outside the
/// [`plausible_heights_m`] of the photo's recorded height above take-off
/// (`recorded`, metres).
fn check_height(fix: &mut Fix, recorded: Option<f64>) {
    if let (FixStatus::Localized, Some(h), Some(alt)) = (fix.status, fix.height_m, recorded) {
        let [lo, hi] = plausible_heights_m(alt);
        if !(lo..=hi).contains(&h) {
            demote(
                fix,
                format!(
                    "its height {h:.0} m disagrees with the photo's recorded {alt:.0} m above \
                     take-off (if the ground here lies above or below the take-off point, turn \
                     the height veto off)"
                ),
            );
        }
    }
}

/// Demotes a localized `fix` whose heading is further than the tolerance of
/// `axis = (axis_deg, tolerance_deg)` from the recorded yaw axis.
fn check_heading(fix: &mut Fix, axis: Option<(f64, f64)>) {
    if let (FixStatus::Localized, Some(h), Some((a, tol))) = (fix.status, fix.heading_deg, axis) {
        let d = axis_difference_deg(h, a);
        if d > tol {
            demote(
                fix,
                format!(
                    "its heading {h:.0}° is {d:.0}° from the photo's recorded yaw axis {a:.0}°"
                ),
            );
        }
    }
}

/// Demotes a localized `fix` that fewer than `needed` reranked tiles confirm
/// (`confirming`, see [`MIN_CONFIRMING_TILES`]).
fn check_confirmation(fix: &mut Fix, confirming: usize, needed: usize) {
    if fix.status == FixStatus::Localized && confirming < needed {
        demote(
            fix,
            format!(
                "too few reference tiles confirm it: needed {needed}, got {confirming} \
                 (one tile alone can agree by chance or by repeated structure)"
            ),
        );
    }
}

/// `fix` made a fallback without a position, because its pose is not
/// trustworthy (`why`: it contradicts the photo's metadata or lacks
/// confirmation).
fn demote(fix: &mut Fix, why: String) {
    fix.status = FixStatus::Fallback;
    fix.solved = None;
    fix.lat_deg = None;
    fix.lon_deg = None;
    fix.reason = Some(format!("the camera pose is not trustworthy: {why}"));
}

/// `c` with its RANSAC result discarded (too little support).
fn unsupported(mut c: RankedCandidate, score: RerankScore) -> RankedCandidate {
    c.inliers.clear();
    c.transform = None;
    c.score = score.no_support();
    c
}

fn better(a: &RankedCandidate, b: &RankedCandidate, score: RerankScore) -> bool {
    match score {
        RerankScore::FDist => {
            a.score < b.score || (a.score == b.score && a.inliers.len() > b.inliers.len())
        }
        RerankScore::FNum => a.score > b.score,
    }
}

/// Largest DJI relative altitude (metres above the take-off point) taken as
/// a fact about the photo. DJI firmware limits flight to 500 m above take-off
/// and small-UAS rules to 120 m, so a larger value is a damaged or hostile
/// tag: it is ignored (no scale prior, no height prior or veto), as for a
/// photo without altitude. Taken at its word, the parser's bound of 100 km
/// would ask for the most covering crops per view and veto every fix.
pub const MAX_RELATIVE_ALTITUDE_M: f64 = 1000.0;

/// Largest relative difference between a DJI `DewarpData` focal length and
/// the EXIF estimate ([`Camera::from_exif`]) for the calibration to be used:
/// the estimate is within 5 % for a known sensor (35 mm-equivalent reading),
/// while a photo resized after capture is off by its resize factor.
pub const DEWARP_FOCAL_TOLERANCE: f64 = 0.15;

/// The lens of a photo (its metadata `md`, in the displayed orientation)
/// whose DJI XMP carries a `DewarpData` calibration
/// ([`crate::imagery::photo::DjiXmp::dewarp_data`]): its K (principal point from the
/// photo centre) and OpenCV coefficients, checked by [`Lens::new`].
///
/// `Ok(None)` without such a calibration. `Err(note)` — a sentence saying
/// why it was ignored — when `DewarpFlag` says the pixels are already
/// dewarped, when the photo is stored turned (EXIF orientation ≠ 1), when
/// its focal length is not within [`DEWARP_FOCAL_TOLERANCE`] of the EXIF
/// estimate `exif` (unless that is only the default field of view), or when
/// the model does not fit the photo.
pub fn dji_lens(
    md: &PhotoMetadata,
    exif: &Camera,
    source: IntrinsicsSource,
) -> std::result::Result<Option<Lens>, String> {
    let Some(dji) = md.dji.as_ref() else { return Ok(None) };
    let Some(v) = dji.dewarp_data else { return Ok(None) };
    if dji.dewarp_flag == Some(1.0) {
        return Err(
            "DewarpData ignored: DewarpFlag says the camera already dewarped the pixels".into()
        );
    }
    if md.orientation != 1 {
        return Err(format!(
            "DewarpData ignored: the photo is stored turned (EXIF orientation {}), the calibration is of the sensor's rows and columns",
            md.orientation
        ));
    }
    let [fx, fy, dx, dy, k1, k2, p1, p2, k3] = v;
    if source != IntrinsicsSource::DefaultFov {
        let ratio = fx / exif.fx;
        if !((1.0 - DEWARP_FOCAL_TOLERANCE)..=(1.0 + DEWARP_FOCAL_TOLERANCE)).contains(&ratio) {
            return Err(format!(
                "DewarpData ignored: its focal length {fx:.1} px is {ratio:.2}× the EXIF one ({:.1} px), so it is not of this image's size (a resized photo?)",
                exif.fx
            ));
        }
    }
    let (w, h) = (exif.width, exif.height);
    let camera =
        Camera::new(w, h, fx, fy, (f64::from(w) - 1.0) / 2.0 + dx, (f64::from(h) - 1.0) / 2.0 + dy)
            .map_err(|e| format!("DewarpData ignored: {e}"))?;
    let distortion = Distortion { k1, k2, p1, p2, k3, ..Distortion::default() };
    Lens::new(camera, distortion).map(Some).map_err(|e| format!("DewarpData ignored: {e}"))
}

/// The photo's DJI relative altitude, metres, when finite, positive and at
/// most [`MAX_RELATIVE_ALTITUDE_M`].
pub fn relative_altitude_m(photo: &Photo) -> Option<f64> {
    photo
        .metadata
        .dji?
        .relative_altitude_m
        .filter(|a| a.is_finite() && *a > 0.0 && *a <= MAX_RELATIVE_ALTITUDE_M)
}

/// Ground metres per photo pixel of a nadir photo: DJI relative altitude ÷
/// focal length in pixels, when the photo has a [`relative_altitude_m`]
/// above 1 m and its gimbal is within [`NADIR_PITCH_TOLERANCE_DEG`] of nadir
/// (or reports no pitch).
pub fn scale_prior_m(photo: &Photo, camera: &Camera) -> Option<f64> {
    let dji = photo.metadata.dji?;
    let alt = relative_altitude_m(photo).filter(|a| *a > 1.0)?;
    if let Some(p) = dji.gimbal_pitch_deg {
        if (p + 90.0).abs() > NADIR_PITCH_TOLERANCE_DEG {
            return None;
        }
    }
    Some(alt / camera.fx)
}

/// True when the photo's DJI gimbal pitch is within
/// [`NADIR_SOLVER_TOLERANCE_DEG`] of straight down.
pub fn is_nadir(photo: &Photo) -> bool {
    photo
        .metadata
        .dji
        .and_then(|d| d.gimbal_pitch_deg)
        .is_some_and(|p| (p + 90.0).abs() <= NADIR_SOLVER_TOLERANCE_DEG)
}

/// The photo's DJI gimbal yaw (else flight yaw), degrees, when finite.
fn yaw_deg(photo: &Photo) -> Option<f64> {
    photo.metadata.dji.and_then(|d| d.gimbal_yaw_deg.or(d.flight_yaw_deg)).filter(|y| y.is_finite())
}

/// Rotations (degrees) of the rotation search for `photo`.
pub fn rotations(photo: &Photo, search: RotationSearch) -> Vec<f64> {
    let steps =
        |n: u32| (0..n.max(1)).map(|k| 360.0 * f64::from(k) / f64::from(n.max(1))).collect();
    match search {
        RotationSearch::Steps(n) => steps(n),
        RotationSearch::Auto => {
            match yaw_deg(photo) {
                // Image-up points to azimuth y (clockwise from north), so north lies y
                // counter-clockwise of it on screen: turning the photo clockwise by y
                // (a positive View rotation) puts north up.
                Some(y) if y.is_finite() => vec![wrap(y), wrap(y + 180.0)],
                _ => steps(DEFAULT_ROTATION_STEPS),
            }
        }
    }
}

fn wrap(deg: f64) -> f64 {
    let d = deg % 360.0;
    if d < 0.0 {
        d + 360.0
    } else {
        d
    }
}

/// Distance in metres between two positions: planar in the UTM zone of `a`
/// (what a local error is measured in), or the great-circle distance on a
/// sphere of the WGS84 mean radius where `b` is beyond that zone's reach (a
/// fix in another region is still an error of so many kilometres). `None`
/// only for positions that are not valid latitude/longitude.
pub fn horizontal_distance_m(a: LatLon, b: LatLon) -> Option<f64> {
    let ua = to_utm(a).ok()?;
    match crate::geo::projection::to_utm_in(b, ua.zone) {
        Ok(ub) => Some(libm::hypot(ua.easting_m - ub.easting_m, ua.northing_m - ub.northing_m)),
        Err(_) => {
            b.validate().ok()?;
            Some(crate::geo::projection::great_circle_distance_m(a, b))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 400 × 225 FC300S photo (EXIF focal length 3.61 mm: fx ≈ 234 px)
    /// with the given DJI dewarp tags and EXIF orientation.
    fn dji_photo(dewarp: Option<[f64; 9]>, flag: Option<f64>, orientation: u16) -> Photo {
        Photo {
            image: image::RgbImage::new(400, 225),
            metadata: crate::imagery::photo::PhotoMetadata {
                format: crate::imagery::photo::ImageFormat::Jpeg,
                width: 400,
                height: 225,
                orientation,
                gps: None,
                focal_length_mm: Some(3.61),
                focal_35mm_mm: Some(20.0),
                make: Some("DJI".into()),
                model: Some("FC300S".into()),
                datetime_original: None,
                dji: Some(crate::imagery::photo::DjiXmp {
                    dewarp_data: dewarp,
                    dewarp_flag: flag,
                    ..Default::default()
                }),
                notes: Vec::new(),
            },
        }
    }

    #[test]
    fn dji_dewarp_data_is_used_only_where_it_fits_the_image() {
        let cal = [236.0, 235.0, 1.5, -2.0, -0.1, 0.02, 0.001, -0.001, 0.0];
        let photo = dji_photo(Some(cal), Some(0.0), 1);
        let opts = LocateOptions::default();
        let (camera, source, lens, note) = Localizer::camera_of(&photo, &opts).unwrap();
        assert_eq!(source, IntrinsicsSource::DjiDewarpData);
        assert_eq!((camera.fx, camera.fy), (236.0, 235.0));
        // The principal point is given from the photo centre.
        assert_eq!((camera.cx, camera.cy), (199.5 + 1.5, 112.0 - 2.0));
        assert_eq!(lens.unwrap().distortion.k1, -0.1);
        assert!(note.is_empty(), "{note:?}");
        // Switched off, or absent: the EXIF pinhole, no lens.
        let off = LocateOptions { dewarp: false, ..LocateOptions::default() };
        let (c, s, l, n) = Localizer::camera_of(&photo, &off).unwrap();
        assert_eq!((s, l, n), (IntrinsicsSource::SensorWidth, None, Vec::new()));
        assert!((c.fx - 234.04).abs() < 0.01, "{}", c.fx);
        assert_eq!(Localizer::camera_of(&dji_photo(None, None, 1), &opts).unwrap().2, None);
        // Ignored, with the reason: already dewarped, stored turned, a resized photo,
        // a model that folds within the photo.
        let mut resized = cal;
        resized[0] *= 2.0;
        resized[1] *= 2.0;
        let mut folding = cal;
        folding[4] = -0.9;
        for (photo, why) in [
            (dji_photo(Some(cal), Some(1.0), 1), "already dewarped"),
            (dji_photo(Some(cal), None, 6), "orientation 6"),
            (dji_photo(Some(resized), None, 1), "2.02× the EXIF one"),
            (dji_photo(Some(folding), None, 1), "folds"),
        ] {
            let (c, s, l, n) = Localizer::camera_of(&photo, &opts).unwrap();
            assert_eq!((s, l), (IntrinsicsSource::SensorWidth, None));
            assert!((c.fx - 234.04).abs() < 0.01);
            let [n] = n.as_slice() else { panic!("{n:?}") };
            assert!(n.starts_with("DewarpData ignored") && n.contains(why), "{n}");
        }
    }

    #[test]
    fn given_distortion_needs_given_intrinsics() {
        let photo = dji_photo(None, None, 1);
        let d = Distortion { k1: -0.05, ..Distortion::default() };
        let alone = LocateOptions { distortion: Some(d), ..LocateOptions::default() };
        let e = Localizer::camera_of(&photo, &alone).unwrap_err();
        assert!(e.to_string().contains("give the intrinsics too"), "{e}");
        let both = LocateOptions {
            intrinsics: Some([240.0, 240.0, 199.5, 112.0]),
            distortion: Some(d),
            ..LocateOptions::default()
        };
        let (c, s, l, _) = Localizer::camera_of(&photo, &both).unwrap();
        assert_eq!((s, c.fx), (IntrinsicsSource::Given, 240.0));
        assert_eq!(l.unwrap().distortion, d);
    }

    #[test]
    fn tiles_group_into_scale_levels_by_network_gsd() {
        // Two regions at 50 m (0.223 m/px, edge tiles a little off) and one at 100 m.
        let gsd = [0.446, 0.223, 0.229, 0.45, 0.221, 0.446];
        let (levels, of) = scale_levels(&gsd);
        assert_eq!(levels.len(), 2, "{levels:?}");
        assert_eq!(levels[0].1, vec![1, 2, 4]);
        assert_eq!(levels[1].1, vec![0, 3, 5]);
        assert_eq!((levels[0].0, levels[1].0), (0.223, 0.446));
        assert_eq!(of, vec![1, 0, 0, 1, 0, 1]);
        // One side: one level, whatever the rounding of edge tiles.
        let (one, of) = scale_levels(&[0.45, 0.446, 0.47]);
        assert_eq!((one.len(), of), (1, vec![0, 0, 0]));
        // A chain of small steps does not merge levels 2× apart: each level is
        // measured from its own finest tile.
        let chain: Vec<f64> = (0..10).map(|i| 1.0 + 0.09 * f64::from(i)).collect();
        let (levels, _) = scale_levels(&chain);
        assert!(levels.len() >= 5, "{levels:?}");
    }

    #[test]
    fn distances_beyond_a_utm_zone_are_great_circle_metres() {
        let brighton = LatLon { lat_deg: 46.8426, lon_deg: -91.9945 };
        let near = LatLon { lat_deg: 46.8426, lon_deg: -91.9932 };
        let d = horizontal_distance_m(brighton, near).unwrap();
        assert!((d - 99.0).abs() < 1.0, "{d}");
        // A quarter of the equator: π/2 · mean radius.
        let (a, b) =
            (LatLon { lat_deg: 0.0, lon_deg: 0.0 }, LatLon { lat_deg: 0.0, lon_deg: 90.0 });
        let q = horizontal_distance_m(a, b).unwrap();
        assert!((q - std::f64::consts::FRAC_PI_2 * 6_371_008.8).abs() < 1e-3, "{q}");
        // Brighton Beach (Duluth) to the aero-vloc map (Moscow region): about
        // 8 000 km, whichever end the zone is taken from.
        let moscow = LatLon { lat_deg: 55.5423, lon_deg: 38.2462 };
        let (x, y) = (
            horizontal_distance_m(brighton, moscow).unwrap(),
            horizontal_distance_m(moscow, brighton).unwrap(),
        );
        assert!((7.5e6..8.5e6).contains(&x) && (x - y).abs() < 1e-6, "{x} {y}");
        assert_eq!(horizontal_distance_m(brighton, LatLon { lat_deg: 95.0, lon_deg: 0.0 }), None);
    }

    #[test]
    fn a_fix_needs_the_confirming_tiles() {
        let mut f = Fix {
            status: FixStatus::Localized,
            lat_deg: Some(46.8),
            lon_deg: Some(-92.0),
            height_m: Some(40.0),
            heading_deg: Some(45.0),
            tilt_deg: Some(0.0),
            inliers: 30,
            correspondences: 40,
            rmse_px: Some(2.0),
            covariance_en_m2: Some([[1.0, 0.0], [0.0, 1.0]]),
            reason: None,
            footprint_latlon: None,
            position_crs: None,
            rotation_w2c: None,
            top_tiles: vec![0, 1],
            solved: None,
        };
        check_confirmation(&mut f, 2, MIN_CONFIRMING_TILES);
        assert_eq!(f.status, FixStatus::Localized);
        check_confirmation(&mut f, 1, MIN_CONFIRMING_TILES);
        assert_eq!((f.status, f.lat_deg, f.solved), (FixStatus::Fallback, None, None));
        assert!(f.reason.as_deref().is_some_and(|r| r.contains("needed 2, got 1")), "{f:?}");
    }

    #[test]
    fn wrap_and_rotation_steps() {
        assert_eq!(wrap(-45.0), 315.0);
        assert_eq!(wrap(725.0), 5.0);
        let mut png = Vec::new();
        image::DynamicImage::ImageRgb8(image::RgbImage::new(4, 4))
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        let p = decode_photo(&png, &Limits::default()).unwrap();
        assert_eq!(rotations(&p, RotationSearch::Steps(4)), vec![0.0, 90.0, 180.0, 270.0]);
        assert_eq!(rotations(&p, RotationSearch::Auto).len(), DEFAULT_ROTATION_STEPS as usize);
        let mut q = p.clone();
        q.metadata.dji = Some(crate::imagery::photo::DjiXmp {
            gimbal_yaw_deg: Some(45.0),
            ..Default::default()
        });
        assert_eq!(rotations(&q, RotationSearch::Auto), vec![45.0, 225.0]);
    }

    #[test]
    fn scale_prior_needs_altitude_and_a_near_nadir_gimbal() {
        let mut png = Vec::new();
        image::DynamicImage::ImageRgb8(image::RgbImage::new(4, 4))
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        let mut p = decode_photo(&png, &Limits::default()).unwrap();
        let cam = Camera::new(4000, 2250, 2340.0, 2340.0, 1999.5, 1124.5).unwrap();
        assert_eq!(scale_prior_m(&p, &cam), None, "no XMP, no prior");
        let dji = |alt, pitch| {
            Some(crate::imagery::photo::DjiXmp {
                relative_altitude_m: alt,
                gimbal_pitch_deg: pitch,
                ..Default::default()
            })
        };
        p.metadata.dji = dji(Some(40.0), Some(-89.9));
        assert!((scale_prior_m(&p, &cam).unwrap() - 40.0 / 2340.0).abs() < 1e-15);
        p.metadata.dji = dji(Some(40.0), None);
        assert!(scale_prior_m(&p, &cam).is_some(), "no pitch recorded: assumed nadir");
        p.metadata.dji = dji(Some(40.0), Some(-45.0));
        assert_eq!(scale_prior_m(&p, &cam), None, "oblique gimbal");
        p.metadata.dji = dji(Some(0.5), Some(-90.0));
        assert_eq!(scale_prior_m(&p, &cam), None, "on the ground");
        assert_eq!(relative_altitude_m(&p), Some(0.5));
        p.metadata.dji = dji(Some(MAX_RELATIVE_ALTITUDE_M), Some(-90.0));
        assert!(scale_prior_m(&p, &cam).is_some());
        for absurd in [MAX_RELATIVE_ALTITUDE_M + 1.0, 99_000.0, f64::NAN, -40.0] {
            p.metadata.dji = dji(Some(absurd), Some(-90.0));
            assert_eq!(scale_prior_m(&p, &cam), None, "altitude {absurd}");
            assert_eq!(relative_altitude_m(&p), None, "altitude {absurd}");
        }
    }

    #[test]
    fn horizontal_distance_is_planar_utm_metres() {
        let a = LatLon { lat_deg: 46.8426, lon_deg: -91.9945 };
        let b = LatLon { lat_deg: 46.8426 + 100.0 / 111_180.0, lon_deg: -91.9945 };
        let d = horizontal_distance_m(a, b).unwrap();
        assert!((d - 100.0).abs() < 0.5, "{d}");
        assert_eq!(horizontal_distance_m(a, a), Some(0.0));
    }
}

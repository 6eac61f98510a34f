//! What [`super::Localizer::locate`] reports: [`LocateReport`] and its parts,
//! serialized as the CLI's and the worker's JSON.

use crate::imagery::camera::{Camera, IntrinsicsSource};
use crate::imagery::lens::Distortion;
use crate::pipeline::position::{CrsPosition, EstimateStatus, PoseModel};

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

/// Most matches [`LocateReport::best_tile_matches`] lists.
pub const MAX_REPORTED_MATCHES: usize = 500;

/// The RANSAC inliers between the photo and its best reranked tile, for the
/// user to judge the match by eye.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TileMatches {
    /// Tile id in the bundle.
    pub tile_id: usize,
    /// Tile name.
    pub name: String,
    /// `[photo x, photo y, tile x, tile y]`: the photo's upright pixels
    /// (EXIF orientation applied) and the tile image's own pixels (crate
    /// pixel convention), in ascending photo keypoint order; at most
    /// [`MAX_REPORTED_MATCHES`] (the first ones).
    pub pairs: Vec<[f64; 4]>,
}

/// The pooled pose of one place among the reranked top-N (tiles within
/// [`super::POOL_RADIUS_M`] of the place's best-ranked supported tile).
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
    /// `[east, north]` metres from the fix to where this tile's inliers put
    /// the photo (the ground under its principal point); `None` when they
    /// cannot say (too few, in a line, another region).
    pub offset_m: Option<[f64; 2]>,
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

/// Outcome of one run ("not localized" is an outcome, not an error): the
/// status of a [`LocateReport`] and of each `skyloc eval` row.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LocateStatus {
    /// A trusted pose.
    Localized,
    /// No trustworthy position.
    NotLocalized,
}

impl LocateStatus {
    /// The serialized name: `localized` or `not_localized`.
    pub fn name(self) -> &'static str {
        match self {
            LocateStatus::Localized => "localized",
            LocateStatus::NotLocalized => "not_localized",
        }
    }

    /// [`LocateStatus::Localized`] when `localized`.
    pub fn of(localized: bool) -> Self {
        if localized {
            LocateStatus::Localized
        } else {
            LocateStatus::NotLocalized
        }
    }
}

impl From<EstimateStatus> for LocateStatus {
    /// Only a trusted estimate is localized: a fallback's position is a
    /// hint ([`LocateReport::approximate`]), not a fix.
    fn from(s: EstimateStatus) -> Self {
        LocateStatus::of(s == EstimateStatus::Localized)
    }
}

impl std::fmt::Display for LocateStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// Everything [`super::Localizer::locate`] found, serializable as the CLI's and the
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
    pub pose_model: PoseModel,
    /// PnP inliers.
    pub inliers: usize,
    /// Pooled correspondences.
    pub correspondences: usize,
    /// RMS reprojection error of the inliers, photo pixels.
    pub rmse_px: Option<f64>,
    /// The PnP inlier threshold the fix's inliers met, photo pixels
    /// (localized only): `rmse_px` near 0.7 of it is what inliers scattered
    /// uniformly within it give.
    pub pnp_threshold_px: Option<f64>,
    /// East/north position covariance, m² ([`crate::pipeline::position::PositionEstimate::covariance_en_m2`]:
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
    /// The inlier matches of the reranked top-1 tile; `None` when it has none.
    pub best_tile_matches: Option<TileMatches>,
    /// The pooled pose of each place among the top-N, in rank order.
    pub places: Vec<PlaceReport>,
    /// The reranked tile with the most RANSAC inliers that mostly disagree
    /// with the fix's pose (localized fixes only).
    pub rival: Option<RivalReport>,
    /// Reranked tiles that confirm the pose of the reported place on their
    /// own (see [`super::MIN_CONFIRMING_TILES`]); 0 when that place had no pose.
    pub confirming_tiles: usize,
    /// Tiles whose consensus contradicts the fix yet is strong enough to be
    /// another place the photo may show ([`super::COMPETING_INLIER_FRACTION`]);
    /// `covariance_m2` spans them.
    pub competing_tiles: usize,
    /// Global top-K.
    pub global_top50: Vec<GlobalHit>,
    /// When the photo was taken, `YYYY-MM-DDTHH:MM:SS`: its EXIF
    /// DateTimeOriginal on the camera's local clock, with no time zone (EXIF
    /// records none); `None` when absent or malformed
    /// ([`crate::imagery::photo::capture_time`]).
    pub captured: Option<String>,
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

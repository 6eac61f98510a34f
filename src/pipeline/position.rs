//! From reranked candidates to a position fix: the end of stage 4.
//!
//! The inlier pairs of the top reranked tiles (spec §6.1, §9 row 18) are
//! pooled: each tile keypoint is lifted onto the ground plane `up = 0`
//! through its tile's georeference, in one [`GroundFrame`] centred on one of
//! the pooled tiles (so the solver never sees UTM magnitudes, §9 row 17). One planar PnP
//! ([`solve_planar_pnp`]) gives the camera centre, which is converted back to
//! latitude/longitude, and to the top tile's own CRS coordinates. Tiles in a
//! local metric CRS without geographic anchor ([`Crs::LocalMetric`], e.g.
//! the anonymised OrthoLoC data) are solved in their own metres: the fix then
//! has CRS coordinates and a world→camera rotation, but no latitude/longitude.
//!
//! A solve that the PnP trust checks reject is never reported as a fix: the
//! result is [`EstimateStatus::Fallback`] at the top-1 tile's centre, with the
//! reason, so a caller can show "approximately here" without claiming metres.
//! When no candidate has any RANSAC support the photo is
//! [`EstimateStatus::NotLocalized`].

use std::fmt;

use crate::error::{Error, Result, ResultExt};
use crate::geo::georef::{Crs, TileGeoref};
use crate::geo::projection::{LatLon, LocalFrame};
use crate::geometry::pnp::nadir::{solve_nadir_pnp, NadirPrior};
use crate::geometry::pnp::{solve_planar_pnp, Correspondence, PnpOutcome, PnpParams};
use crate::imagery::camera::Camera;
use crate::pipeline::rerank::{RankedCandidate, DEFAULT_TOP_N};

/// Standard deviation, in ground pixels of the reference imagery, of the
/// position error that the PnP covariance cannot see, added on each axis of
/// a fix's covariance.
///
/// The PnP covariance treats the pixel errors of the pooled pairs as
/// independent, so with 200 inliers it shrinks to centimetres (±0.1 m at
/// 95 % for a Brighton photo whose fix lies 1.3 m from its GNSS). What every
/// pair shares is not in it: the reference's own georeferencing and
/// resampling, and that a feature is placed in the reference to no better
/// than about one of its pixels, however finely the tile was resampled for
/// the network. One pixel (0.5 m for the Brighton orthophoto) is a floor
/// for that, not a calibration: no figure of the orthophotos' absolute
/// accuracy comes with the data.
pub const REFERENCE_PIXEL_STD: f64 = 1.0;

/// Settings of the fix stage.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PositionParams {
    /// PnP settings with pixel thresholds for a 500 px query (the paper's
    /// frame); [`PnpParams::scaled_for_image`] adapts them to the photo.
    pub pnp: PnpParams,
    /// How many reranked candidates pool their inliers (paper: 5).
    pub candidates: usize,
    /// Photo pixels per pixel of the image the keypoints were detected in
    /// (the network view), when known. The paper's thresholds are pixels of
    /// the image its network saw; when the network saw the photo smaller than
    /// the paper's 500 px query, keypoints are that much coarser in photo
    /// pixels and the thresholds grow with them
    /// ([`PnpParams::scaled_for_features`]).
    pub photo_px_per_feature_px: Option<f64>,
    /// The pose model: [`PoseModel::Nadir`] for a camera known to look
    /// straight down (a gimbal-stabilized nadir photo). Serialized as the
    /// flag `nadir` (`true` for [`PoseModel::Nadir`]).
    #[serde(rename = "nadir", with = "nadir_flag")]
    pub pose_model: PoseModel,
    /// Ground distance, metres, within which two pooled correspondences of
    /// the same photo keypoint are one observation ([`merge_duplicates`]);
    /// `None` keeps every pair. Overlapping tiles see the same ground, so a
    /// photo keypoint matched in four overlapping tiles would otherwise count
    /// as four inliers, and the trust checks ([`PnpParams::min_inliers`],
    /// the σ bound) would count evidence that is not independent.
    pub merge_radius_m: Option<f64>,
    /// Recorded height and heading the nadir solver's RANSAC hypotheses
    /// must agree with (empty: no prior). Not used by the general solver.
    pub prior: NadirPrior,
    /// The photo's corners (TL, TR, BR, BL) in the camera's pixels, for the
    /// ground footprint; `None` is the image rectangle. A dewarped photo's
    /// corners lie outside it ([`crate::imagery::lens::Lens::ideal_corners`]).
    pub image_corners_px: Option<[[f64; 2]; 4]>,
}

/// How a pose is solved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseModel {
    /// The general 6-DoF planar PnP ([`solve_planar_pnp`]).
    #[default]
    General,
    /// The vertical known, 4 DoF
    /// ([`crate::geometry::pnp::nadir::solve_nadir_pnp`]).
    Nadir,
}

/// [`PoseModel`] as the boolean `nadir` of [`PositionParams`]' serialized form.
mod nadir_flag {
    use super::PoseModel;

    pub fn serialize<S: serde::Serializer>(m: &PoseModel, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bool(*m == PoseModel::Nadir)
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PoseModel, D::Error> {
        let nadir = <bool as serde::Deserialize>::deserialize(d)?;
        Ok(if nadir { PoseModel::Nadir } else { PoseModel::General })
    }
}

impl Default for PositionParams {
    fn default() -> Self {
        PositionParams {
            pnp: PnpParams::default(),
            candidates: DEFAULT_TOP_N,
            photo_px_per_feature_px: None,
            pose_model: PoseModel::General,
            merge_radius_m: None,
            prior: NadirPrior::default(),
            image_corners_px: None,
        }
    }
}

/// How trustworthy a [`PositionEstimate`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateStatus {
    /// PnP passed every trust check: position, height, heading, covariance.
    Localized,
    /// PnP was not trusted; the position is the top-1 tile's centre.
    Fallback,
    /// No reference tile supports the photo; no position.
    NotLocalized,
}

/// The answer to "where was the drone?".
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PositionEstimate {
    /// Trust level, see [`EstimateStatus`].
    pub status: EstimateStatus,
    /// WGS84 latitude of the camera centre (or the fallback tile centre), degrees.
    pub lat_deg: Option<f64>,
    /// WGS84 longitude, degrees.
    pub lon_deg: Option<f64>,
    /// Camera height above the ground plane, metres (localized only).
    pub height_m: Option<f64>,
    /// Azimuth of the image's up direction, degrees clockwise from grid
    /// north of the local frame ([`crate::geometry::pnp::Pose::heading_deg`]).
    pub heading_deg: Option<f64>,
    /// Optical axis angle from nadir, degrees.
    pub tilt_deg: Option<f64>,
    /// PnP inliers (0 unless a pose was refined).
    pub inliers: usize,
    /// Pooled 2-D ↔ ground correspondences given to PnP.
    pub correspondences: usize,
    /// RMS reprojection error of the inliers in photo pixels.
    pub rmse_px: Option<f64>,
    /// East/north covariance of the position, m² (localized only): the
    /// PnP's first-order covariance under independent pixel noise, or its
    /// jackknife over photo regions where that is larger
    /// ([`reported_covariance`]), plus, on each axis, the variance of
    /// [`REFERENCE_PIXEL_STD`] ground pixels of the coarsest pooled tile.
    /// The trust checks use the first-order one (`σ` in
    /// [`PnpParams::max_position_std_m`]).
    pub covariance_en_m2: Option<[[f64; 2]; 2]>,
    /// Plain-language reason when not localized.
    pub reason: Option<String>,
    /// Where the photo's four corners (top-left, top-right, bottom-right,
    /// bottom-left) meet the ground plane, WGS84 `[lat, lon]` degrees
    /// (localized only; `None` when a corner ray misses the ground).
    pub footprint_latlon: Option<Vec<[f64; 2]>>,
    /// The camera centre (or fallback tile centre) in the top tile's CRS:
    /// UTM easting/northing, local metres, Web Mercator metres, or lon/lat
    /// degrees for EPSG:4326 tiles. The only position of a
    /// [`Crs::LocalMetric`] fix.
    pub position_crs: Option<CrsPosition>,
    /// World → camera rotation (rows = camera x right, y down, z forward, in
    /// east/north/up axes of the ground frame; localized only). For UTM
    /// tiles the axes are grid east/north.
    pub rotation_w2c: Option<[[f64; 3]; 3]>,
    /// Caller tile ids of the candidates that were pooled, best first.
    pub top_tiles: Vec<usize>,
    /// The refined pose behind a localized fix, for checking other evidence
    /// against it ([`PositionEstimate::agreeing_inliers`]).
    #[serde(skip)]
    pub solved: Option<SolvedPose>,
}

/// A refined pose with the frame it was solved in and the reprojection
/// threshold (photo pixels) its inliers met.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolvedPose {
    /// The ground frame of `pose`.
    pub frame: GroundFrame,
    /// World (frame metres) → camera.
    pub pose: crate::geometry::pnp::Pose,
    /// PnP inlier threshold, photo pixels.
    pub threshold_px: f64,
}

impl PositionEstimate {
    /// How many of candidate `c`'s RANSAC inlier pairs the fix's pose
    /// reprojects within its PnP threshold (`tiles[c.tile]` is the
    /// candidate's georeference, `camera` the photo's): `Some(0)` for a fix
    /// without a pose, `None` when the candidate's tile cannot be expressed
    /// in the pose's frame (another region: it cannot agree).
    pub fn agreeing_inliers(
        &self,
        c: &RankedCandidate,
        tiles: &[TileGeoref],
        camera: &Camera,
    ) -> Result<Option<usize>> {
        let Some(s) = &self.solved else { return Ok(Some(0)) };
        let tile = georef_of(tiles, c.tile)?;
        let mut agree = 0;
        for pair in &c.inliers {
            let Ok(world) = lift_to_ground(tile, &s.frame, pair.tile_px) else { return Ok(None) };
            let close = s.pose.project(camera, world).is_some_and(|q| {
                libm::hypot(q[0] - pair.query_px[0], q[1] - pair.query_px[1]) <= s.threshold_px
            });
            agree += usize::from(close);
        }
        Ok(Some(agree))
    }
}

/// A horizontal position in a tile CRS.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CrsPosition {
    /// The CRS, e.g. `EPSG:32615` or `LOCAL`.
    #[serde(serialize_with = "crs_text")]
    pub crs: Crs,
    /// First coordinate: easting / local x (metres), or longitude (degrees).
    pub x: f64,
    /// Second coordinate: northing / local y (metres), or latitude (degrees).
    pub y: f64,
}

fn crs_text<S: serde::Serializer>(crs: &Crs, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.collect_str(crs)
}

/// The metric east/north/up frame a pose is solved in, centred near the
/// photo so the solver sees small numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GroundFrame {
    /// Grid metres of one UTM zone around a geographic origin; tiles of any
    /// geographic CRS (UTM of any zone, EPSG:4326, Web Mercator) lift into it.
    Geographic(LocalFrame),
    /// The metres of a [`Crs::LocalMetric`] CRS minus `origin`; only tiles in
    /// that CRS lift into it, and it has no latitude/longitude.
    Unanchored {
        /// Local CRS `[x, y]` of the frame's origin, metres.
        origin: [f64; 2],
    },
}

impl GroundFrame {
    /// The frame centred on `tile`'s centre.
    pub fn centred_on(tile: &TileGeoref) -> Result<GroundFrame> {
        if tile.transform.crs == Crs::LocalMetric {
            return Ok(GroundFrame::Unanchored {
                origin: tile.transform.pixel_to_crs(tile.centre_pixel()),
            });
        }
        let c = tile.centre_latlon().with_context(|| format!("tile {}", tile.name))?;
        Ok(GroundFrame::Geographic(LocalFrame::from_latlon(c)?))
    }

    /// `[east, north]` metres of pixel `px` of `tile`. `Unsupported` when the
    /// tile's CRS cannot be expressed in this frame (a local CRS in a
    /// geographic frame or the reverse).
    pub fn pixel_to_local(&self, tile: &TileGeoref, px: [f64; 2]) -> Result<[f64; 2]> {
        match self {
            GroundFrame::Geographic(f) => tile.transform.pixel_to_local(f, px),
            GroundFrame::Unanchored { origin } if tile.transform.crs == Crs::LocalMetric => {
                let xy = tile.transform.pixel_to_crs(px);
                Ok([xy[0] - origin[0], xy[1] - origin[1]])
            }
            GroundFrame::Unanchored { .. } => Err(Error::unsupported(
                format!("tile {}", tile.name),
                "a geographic tile cannot be pooled with tiles of a local metric CRS",
            )),
        }
    }

    /// WGS84 position of local `[east, north]`; `None` for an unanchored frame.
    pub fn local_to_latlon(&self, en: [f64; 2]) -> Result<Option<LatLon>> {
        match self {
            GroundFrame::Geographic(f) => f.local_to_latlon(en).map(Some),
            GroundFrame::Unanchored { .. } => Ok(None),
        }
    }

    /// Local `[east, north]` in `tile`'s CRS coordinates (inverse of
    /// [`GroundFrame::pixel_to_local`] followed by the tile's pixel → CRS).
    pub fn local_to_crs(&self, tile: &TileGeoref, en: [f64; 2]) -> Result<CrsPosition> {
        let crs = tile.transform.crs;
        let xy = match self {
            GroundFrame::Geographic(f) => {
                let px = tile.transform.local_to_pixel(f, en)?;
                tile.transform.pixel_to_crs(px)
            }
            GroundFrame::Unanchored { origin } => [en[0] + origin[0], en[1] + origin[1]],
        };
        Ok(CrsPosition { crs, x: xy[0], y: xy[1] })
    }
}

impl PositionEstimate {
    fn not_localized(reason: impl Into<String>) -> PositionEstimate {
        PositionEstimate {
            status: EstimateStatus::NotLocalized,
            lat_deg: None,
            lon_deg: None,
            height_m: None,
            heading_deg: None,
            tilt_deg: None,
            inliers: 0,
            correspondences: 0,
            rmse_px: None,
            covariance_en_m2: None,
            reason: Some(reason.into()),
            footprint_latlon: None,
            position_crs: None,
            rotation_w2c: None,
            top_tiles: Vec::new(),
            solved: None,
        }
    }
}

impl fmt::Display for PositionEstimate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let status = match self.status {
            EstimateStatus::Localized => "localized",
            EstimateStatus::Fallback => "not localized (approximate: top-1 tile centre)",
            EstimateStatus::NotLocalized => "not localized",
        };
        writeln!(f, "status      {status}")?;
        if let (Some(lat), Some(lon)) = (self.lat_deg, self.lon_deg) {
            writeln!(f, "position    {lat:.7}, {lon:.7}")?;
        } else if let Some(p) = self.position_crs {
            writeln!(f, "position    x {:.2}, y {:.2} ({})", p.x, p.y, p.crs)?;
        }
        if let Some(h) = self.height_m {
            writeln!(f, "height      {h:.1} m above ground")?;
        }
        if let Some(h) = self.heading_deg {
            writeln!(f, "heading     {h:.1}°")?;
        }
        if let Some(c) = self.covariance_en_m2 {
            writeln!(
                f,
                "σ east/north {:.2} m / {:.2} m",
                c[0][0].max(0.0).sqrt(),
                c[1][1].max(0.0).sqrt()
            )?;
        }
        write!(f, "inliers     {} of {}", self.inliers, self.correspondences)?;
        if let Some(r) = self.rmse_px {
            write!(f, " (RMSE {r:.2} px)")?;
        }
        if let Some(reason) = &self.reason {
            write!(f, "\nreason      {reason}")?;
        }
        Ok(())
    }
}

/// One photo pixel and the ground point (on the local ground plane) it sees.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GroundCorrespondence {
    /// Photo pixel, crate pixel convention.
    pub image_px: [f64; 2],
    /// The ground point, WGS84.
    pub ground: LatLon,
}

/// The georeference of caller tile id `id`; a [`Error::BadInput`] naming
/// the id when `tiles` has none.
fn georef_of(tiles: &[TileGeoref], id: usize) -> Result<&TileGeoref> {
    tiles.get(id).ok_or_else(|| {
        Error::bad_input("reranked candidates", format!("tile id {id} has no georeference"))
    })
}

/// A tile pixel lifted to the ground plane of `frame`: `(east, north, 0)` metres.
pub fn lift_to_ground(tile: &TileGeoref, frame: &GroundFrame, px: [f64; 2]) -> Result<[f64; 3]> {
    let [e, n] = frame.pixel_to_local(tile, px)?;
    Ok([e, n, 0.0])
}

/// The inlier pairs of the first `count` candidates of `ranked`, lifted to
/// `frame`'s ground plane. `tiles[c.tile]` is the georeference of candidate `c`.
///
/// The pairs come in the order of their tiles' names (then tile ids), not in
/// rank order: the pool, and so the RANSAC's samples, depend on which
/// candidates are pooled and not on how ties among them were ranked.
///
/// Errors: a candidate whose tile id has no georeference ([`Error::BadInput`]),
/// or a georeference that cannot be expressed in `frame`.
pub fn pooled_correspondences(
    ranked: &[RankedCandidate],
    tiles: &[TileGeoref],
    frame: &GroundFrame,
    count: usize,
) -> Result<Vec<Correspondence>> {
    lift_pairs(&canonical_order(&ranked[..count.min(ranked.len())], tiles)?, tiles, frame)
}

/// The inlier pairs of `candidates`, in that order, lifted to `frame`'s
/// ground plane.
fn lift_pairs(
    candidates: &[&RankedCandidate],
    tiles: &[TileGeoref],
    frame: &GroundFrame,
) -> Result<Vec<Correspondence>> {
    let mut out = Vec::new();
    for c in candidates {
        let tile = georef_of(tiles, c.tile)?;
        for pair in &c.inliers {
            let world_m = lift_to_ground(tile, frame, pair.tile_px)
                .with_context(|| format!("tile {}", tile.name))?;
            out.push(Correspondence { image_px: pair.query_px, world_m });
        }
    }
    Ok(out)
}

/// `candidates` sorted by their tiles' names, then by tile id: an order
/// that does not change when retrieval or the rerank break ties among equal
/// scores differently (as they do when another region's tiles are added to
/// a bundle and shift the global ranks). Before this order the OrthoLoC
/// frame's fix moved between 1.7 and 5.3 m with the other regions of the
/// bundle; with it, and with the PnP spending its whole sample budget
/// ([`crate::geometry::pnp::DEFAULT_MIN_ITERATIONS`]), it is the same pose for every
/// bundle we built.
fn canonical_order<'a>(
    candidates: &'a [RankedCandidate],
    tiles: &'a [TileGeoref],
) -> Result<Vec<&'a RankedCandidate>> {
    let mut keyed = candidates
        .iter()
        .map(|c| Ok((georef_of(tiles, c.tile)?.name.as_str(), c.tile, c)))
        .collect::<Result<Vec<_>>>()?;
    keyed.sort_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)));
    Ok(keyed.into_iter().map(|(_, _, c)| c).collect())
}

/// `correspondences` with each group of pairs that share a photo keypoint
/// (bit-identical `image_px`) and whose ground points lie within
/// `radius_m` of the group's first point replaced by one pair at their mean
/// ground point. Pairs of one keypoint further apart stay separate
/// hypotheses for RANSAC. Order: by first occurrence.
pub fn merge_duplicates(correspondences: &[Correspondence], radius_m: f64) -> Vec<Correspondence> {
    let key = |c: &Correspondence| (c.image_px[0].to_bits(), c.image_px[1].to_bits());
    let mut order: Vec<usize> = (0..correspondences.len()).collect();
    order.sort_by_key(|&i| (key(&correspondences[i]), i));
    // (first index, sum of world points, count) per merged observation.
    let mut groups: Vec<(usize, [f64; 3], f64)> = Vec::with_capacity(correspondences.len());
    for run in order.chunk_by(|&a, &b| key(&correspondences[a]) == key(&correspondences[b])) {
        let first_group = groups.len();
        for &i in run {
            let w = correspondences[i].world_m;
            let near = groups[first_group..].iter_mut().find(|(g, _, _)| {
                let a = correspondences[*g].world_m;
                libm::hypot(a[0] - w[0], a[1] - w[1]) <= radius_m && (a[2] - w[2]).abs() <= radius_m
            });
            match near {
                Some((_, sum, n)) => {
                    (0..3).for_each(|d| sum[d] += w[d]);
                    *n += 1.0;
                }
                None => groups.push((i, w, 1.0)),
            }
        }
    }
    groups.sort_by_key(|g| g.0);
    groups
        .into_iter()
        .map(|(i, sum, n)| Correspondence {
            image_px: correspondences[i].image_px,
            world_m: sum.map(|v| v / n),
        })
        .collect()
}

/// The position fix of a photo from its reranked candidates (best first, as
/// [`crate::pipeline::rerank::rerank`] returns them).
///
/// `camera` must describe the photo in the pixels its keypoints are given in.
/// Errors only for inconsistent inputs; weak evidence gives
/// [`EstimateStatus::Fallback`] or [`EstimateStatus::NotLocalized`].
pub fn estimate_position(
    ranked: &[RankedCandidate],
    tiles: &[TileGeoref],
    camera: &Camera,
    params: &PositionParams,
) -> Result<PositionEstimate> {
    let supported: Vec<&RankedCandidate> =
        ranked.iter().take(params.candidates).filter(|c| !c.inliers.is_empty()).collect();
    let Some(top) = supported.first() else {
        return Ok(PositionEstimate::not_localized(
            "no reference tile shares enough consistent matches with the photo",
        ));
    };
    let top_tile = georef_of(tiles, top.tile)?;
    // The pool's order and the frame's origin must not depend on rank ties.
    let mut pooled = canonical_order(&ranked[..params.candidates.min(ranked.len())], tiles)?;
    pooled.retain(|c| !c.inliers.is_empty());
    let first = pooled.first().map_or(top.tile, |c| c.tile);
    let frame = GroundFrame::centred_on(georef_of(tiles, first)?)?;
    let mut correspondences = lift_pairs(&pooled, tiles, &frame)?;
    if let Some(r) = params.merge_radius_m.filter(|r| *r > 0.0 && r.is_finite()) {
        correspondences = merge_duplicates(&correspondences, r);
    }
    let mut fix = solve_in_frame(&correspondences, &frame, camera, params, Some(top_tile))?;
    fix.top_tiles = ranked.iter().take(params.candidates).map(|c| c.tile).collect();
    let mut coarsest_m = 0.0f64;
    for c in &pooled {
        let g = georef_of(tiles, c.tile)?;
        coarsest_m = coarsest_m.max(g.ground_sample_distance_m().with_context(|| g.name.clone())?);
    }
    if let Some(cov) = fix.covariance_en_m2.as_mut() {
        add_isotropic_variance(cov, (REFERENCE_PIXEL_STD * coarsest_m).powi(2));
    }
    Ok(fix)
}

/// The covariance a solution reports: its first-order covariance, or its
/// jackknife ([`crate::geometry::pnp::PnpSolution::jackknife_covariance_en_m2`]) when
/// that has the larger largest eigenvalue. Errors shared by a whole part of
/// the view (buildings off the ground plane, a misregistered tile) do not
/// show in the first-order covariance; only a re-fit without that part
/// reveals them (`docs/design.md`, "The reported uncertainty").
pub fn reported_covariance(s: &crate::geometry::pnp::PnpSolution) -> [[f64; 2]; 2] {
    let largest = |[[a, b], [_, d]]: [[f64; 2]; 2]| crate::geometry::pnp::sym2_eigen(a, b, d).0;
    match s.jackknife_covariance_en_m2 {
        Some(j) if largest(j) > largest(s.covariance_en_m2) => j,
        _ => s.covariance_en_m2,
    }
}

/// `cov` with `variance` (m²) added on both axes.
fn add_isotropic_variance(cov: &mut [[f64; 2]; 2], variance: f64) {
    cov[0][0] += variance;
    cov[1][1] += variance;
}

/// The position fix from explicit pixel ↔ ground correspondences (the
/// `skyloc pnp` tool and tests). The local frame is centred on the ground
/// points' mean; an untrusted solve has no fallback position here
/// ([`EstimateStatus::NotLocalized`]).
pub fn position_from_correspondences(
    points: &[GroundCorrespondence],
    camera: &Camera,
    params: &PositionParams,
) -> Result<PositionEstimate> {
    params.pnp.validate()?;
    let Some(first) = points.first() else {
        return Ok(PositionEstimate::not_localized("no correspondences were given"));
    };
    let first_frame = LocalFrame::from_latlon(first.ground)?;
    let mut mean = [0.0f64; 2];
    for p in points {
        let [e, n] = first_frame.latlon_to_local(p.ground)?;
        mean[0] += e / points.len() as f64;
        mean[1] += n / points.len() as f64;
    }
    let frame = LocalFrame::from_latlon(first_frame.local_to_latlon(mean)?)?;
    let correspondences = points
        .iter()
        .map(|p| {
            let [e, n] = frame.latlon_to_local(p.ground)?;
            Ok(Correspondence { image_px: p.image_px, world_m: [e, n, 0.0] })
        })
        .collect::<Result<Vec<_>>>()?;
    let mut fix =
        solve_in_frame(&correspondences, &GroundFrame::Geographic(frame), camera, params, None)?;
    if fix.status == EstimateStatus::Fallback {
        fix.status = EstimateStatus::NotLocalized;
    }
    Ok(fix)
}

/// The photo corners' rays from the camera centre `centre_m` intersected
/// with the ground plane `z = 0` of `frame`, as `[lat, lon]`; `None` when a
/// ray does not point downwards or the frame has no latitude/longitude.
fn ground_footprint(
    pose: &crate::geometry::pnp::Pose,
    centre_m: [f64; 3],
    camera: &Camera,
    corners_px: Option<[[f64; 2]; 4]>,
    frame: &GroundFrame,
) -> Option<Vec<[f64; 2]>> {
    let (w, h) = (f64::from(camera.width) - 0.5, f64::from(camera.height) - 0.5);
    let mut out = Vec::with_capacity(4);
    for px in corners_px.unwrap_or([[-0.5, -0.5], [w, -0.5], [w, h], [-0.5, h]]) {
        let ray = camera.unproject_ray(px);
        let r = &pose.rotation;
        let d: Vec<f64> =
            (0..3).map(|i| r[(0, i)] * ray[0] + r[(1, i)] * ray[1] + r[(2, i)] * ray[2]).collect();
        if d[2] >= -1e-9 {
            return None;
        }
        let t = -centre_m[2] / d[2];
        let ll = frame.local_to_latlon([centre_m[0] + t * d[0], centre_m[1] + t * d[1]]).ok()??;
        out.push([ll.lat_deg, ll.lon_deg]);
    }
    Some(out)
}

/// The PnP fix in `frame`; an untrusted solve falls back to the centre of
/// `fallback` (if given) or has no position.
fn solve_in_frame(
    correspondences: &[Correspondence],
    frame: &GroundFrame,
    camera: &Camera,
    params: &PositionParams,
    fallback: Option<&TileGeoref>,
) -> Result<PositionEstimate> {
    let pnp_params = match params.photo_px_per_feature_px {
        Some(f) => params.pnp.scaled_for_features(camera.width, camera.height, f),
        None => params.pnp.scaled_for_image(camera.width, camera.height),
    };
    let outcome = if params.pose_model == PoseModel::Nadir {
        solve_nadir_pnp(correspondences, camera, &pnp_params, &params.prior)?
    } else {
        solve_planar_pnp(correspondences, camera, &pnp_params)?
    };
    let mut fix = PositionEstimate::not_localized("");
    fix.correspondences = correspondences.len();
    match outcome {
        PnpOutcome::Solved(s) => {
            let en = [s.centre_m[0], s.centre_m[1]];
            let ll = frame.local_to_latlon(en)?;
            fix.status = EstimateStatus::Localized;
            fix.lat_deg = ll.map(|p| p.lat_deg);
            fix.lon_deg = ll.map(|p| p.lon_deg);
            fix.position_crs = fallback.map(|t| frame.local_to_crs(t, en)).transpose()?;
            let r = &s.pose.rotation;
            fix.rotation_w2c = Some(std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])));
            fix.height_m = Some(s.centre_m[2]);
            fix.heading_deg = Some(s.heading_deg);
            fix.tilt_deg = Some(s.tilt_deg);
            fix.inliers = s.inliers.len();
            fix.rmse_px = Some(s.rmse_px);
            fix.covariance_en_m2 = Some(reported_covariance(&s));
            fix.footprint_latlon =
                ground_footprint(&s.pose, s.centre_m, camera, params.image_corners_px, frame);
            fix.reason = None;
            fix.solved = Some(SolvedPose {
                frame: *frame,
                pose: s.pose,
                threshold_px: pnp_params.threshold_px,
            });
        }
        PnpOutcome::Untrusted { rejection, best } => {
            fix.status = EstimateStatus::Fallback;
            if let Some(t) = fallback {
                let [x, y] = t.transform.pixel_to_crs(t.centre_pixel());
                fix.position_crs = Some(CrsPosition { crs: t.transform.crs, x, y });
                if t.transform.crs != Crs::LocalMetric {
                    let ll = t.centre_latlon().with_context(|| format!("tile {}", t.name))?;
                    fix.lat_deg = Some(ll.lat_deg);
                    fix.lon_deg = Some(ll.lon_deg);
                }
            }
            fix.inliers = best.as_ref().map_or(0, |b| b.inliers.len());
            fix.rmse_px = best.as_ref().map(|b| b.rmse_px);
            fix.reason = Some(format!("the camera pose is not trustworthy: {rejection}"));
        }
    }
    Ok(fix)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::georef::{Crs, GeoTransform};
    use crate::geo::projection::{to_utm, UtmZone};
    use crate::pipeline::rerank::InlierPair;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn the_reported_covariance_is_the_larger_of_first_order_and_jackknife() {
        let s =
            |first: [[f64; 2]; 2], jack: Option<[[f64; 2]; 2]>| crate::geometry::pnp::PnpSolution {
                pose: crate::geometry::pnp::Pose::from_centre(Matrix3::identity(), [0.0; 3]),
                centre_m: [0.0; 3],
                heading_deg: 0.0,
                tilt_deg: 0.0,
                inliers: Vec::new(),
                rmse_px: 0.0,
                covariance_en_m2: first,
                jackknife_covariance_en_m2: jack,
                iterations: 0,
            };
        // By the largest eigenvalue, not the trace: a long thin ellipse (4 m² one way)
        // beats a round one (3 m² both ways, trace 6).
        let round = [[3.0, 0.0], [0.0, 3.0]];
        let long = [[2.05, 1.95], [1.95, 2.05]];
        assert_eq!(reported_covariance(&s(round, Some(long))), long);
        assert_eq!(reported_covariance(&s(long, Some(round))), long);
        assert_eq!(reported_covariance(&s(round, None)), round);
    }

    /// A 0.5 m/px, 400 px north-up UTM tile whose top-left corner is at `(e0, n0)`.
    fn tile(name: &str, zone: UtmZone, e0: f64, n0: f64) -> TileGeoref {
        TileGeoref {
            name: name.into(),
            width: 400,
            height: 400,
            transform: GeoTransform {
                crs: Crs::Utm(zone),
                origin_x: e0,
                origin_y: n0,
                pixel_width: 0.5,
                pixel_height: 0.5,
            },
        }
    }

    /// Tiles `a` and `b` (see [`tile`]) whose top-left corners lie 100 m
    /// north of a point near Brighton Beach (returned as UTM), `a`'s 100 m
    /// west of it and `b`'s `b_east_m` east of it (−100: the same ground as
    /// `a`); a 1000 × 750 px, 70° camera; the frame centred on `a`.
    fn two_tiles(
        b_east_m: f64,
    ) -> (crate::geo::projection::Utm, Vec<TileGeoref>, Camera, GroundFrame) {
        let u = to_utm(LatLon { lat_deg: 46.8426, lon_deg: -91.9945 }).unwrap();
        let tiles = vec![
            tile("a", u.zone, u.easting_m - 100.0, u.northing_m + 100.0),
            tile("b", u.zone, u.easting_m + b_east_m, u.northing_m + 100.0),
        ];
        let camera = Camera::from_hfov(1000, 750, 70.0).unwrap();
        let frame = GroundFrame::centred_on(&tiles[0]).unwrap();
        (u, tiles, camera, frame)
    }

    /// A nadir camera 60 m above `(east, north)` of the frame, image up = north.
    fn nadir_pose(centre: [f64; 3]) -> crate::geometry::pnp::Pose {
        // Camera x = east, y = south, z = down.
        let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let t = -(r * Vector3::new(centre[0], centre[1], centre[2]));
        crate::geometry::pnp::Pose { rotation: r, translation: t }
    }

    /// One candidate per tile whose inliers are the tile pixels `tile_px(k)`,
    /// `k < n`, that `pose` sees inside a 1000 × 750 image, exactly projected.
    fn seen_by(
        tiles: &[TileGeoref],
        frame: &GroundFrame,
        pose: &crate::geometry::pnp::Pose,
        camera: &Camera,
        n: usize,
        tile_px: impl Fn(usize) -> [f64; 2],
    ) -> Vec<RankedCandidate> {
        tiles
            .iter()
            .enumerate()
            .map(|(id, t)| {
                let inliers: Vec<InlierPair> = (0..n)
                    .filter_map(|k| {
                        let px = tile_px(k);
                        let q = pose.project(camera, lift_to_ground(t, frame, px).unwrap())?;
                        (q[0] >= 0.0 && q[1] >= 0.0 && q[0] < 1000.0 && q[1] < 750.0).then_some(
                            InlierPair { query_kp: k, tile_kp: k, query_px: q, tile_px: px },
                        )
                    })
                    .collect();
                RankedCandidate {
                    tile: id,
                    global_rank: id,
                    matches: inliers.len(),
                    score: id as f64,
                    inliers,
                    transform: None,
                }
            })
            .collect()
    }

    #[test]
    fn duplicates_of_one_keypoint_merge_within_the_radius_only() {
        let c = |x: f64, e: f64| Correspondence { image_px: [x, 5.0], world_m: [e, 0.0, 0.0] };
        let pts =
            [c(1.0, 10.0), c(2.0, 50.0), c(1.0, 11.0), c(1.0, 30.0), c(2.0, 50.4), c(3.0, 10.0)];
        let m = merge_duplicates(&pts, 1.5);
        let got: Vec<([f64; 2], f64)> = m.iter().map(|c| (c.image_px, c.world_m[0])).collect();
        assert_eq!(
            got,
            vec![([1.0, 5.0], 10.5), ([2.0, 5.0], 50.2), ([1.0, 5.0], 30.0), ([3.0, 5.0], 10.0)]
        );
        assert_eq!(merge_duplicates(&pts, 0.0).len(), pts.len());
        assert!(merge_duplicates(&[], 1.0).is_empty());
    }

    #[test]
    fn a_keypoint_seen_in_overlapping_tiles_counts_once() {
        // The same ground twice: every photo keypoint is matched in both tiles.
        let (_, tiles, camera, frame) = two_tiles(-100.0);
        let pose = nadir_pose([0.0, 0.0, 60.0]);
        let ranked = seen_by(&tiles, &frame, &pose, &camera, 8, |k| {
            [150.0 + 13.0 * k as f64, 160.0 + (k * 37 % 80) as f64]
        });
        assert_eq!(ranked[0].inliers.len(), 8);
        let plain = PositionParams {
            pose_model: PoseModel::Nadir,
            pnp: PnpParams { min_inliers: 12, ..PnpParams::default() },
            ..PositionParams::default()
        };
        let fix = estimate_position(&ranked, &tiles, &camera, &plain).unwrap();
        assert_eq!(
            (fix.status, fix.correspondences, fix.inliers),
            (EstimateStatus::Localized, 16, 16)
        );
        let merged = PositionParams { merge_radius_m: Some(0.5), ..plain };
        let fix = estimate_position(&ranked, &tiles, &camera, &merged).unwrap();
        assert_eq!(fix.correspondences, 8);
        assert_eq!(fix.status, EstimateStatus::Fallback, "8 observations are fewer than 12: {fix}");
    }

    #[test]
    fn pooled_pnp_recovers_the_camera_over_two_tiles() {
        let (u, tiles, camera, frame) = two_tiles(100.0);
        let GroundFrame::Geographic(local) = frame else { panic!("UTM tiles: geographic frame") };
        let truth_local = [35.0, -12.0, 60.0];
        let pose = nadir_pose(truth_local);
        let ranked = seen_by(&tiles, &frame, &pose, &camera, 60, |k| {
            [13.0 + 6.5 * k as f64, 17.0 + (k * 37 % 380) as f64]
        });
        let fix = estimate_position(&ranked, &tiles, &camera, &PositionParams::default()).unwrap();
        assert_eq!(fix.status, EstimateStatus::Localized, "{fix}");
        let want = local.local_to_latlon([truth_local[0], truth_local[1]]).unwrap();
        let got = LatLon { lat_deg: fix.lat_deg.unwrap(), lon_deg: fix.lon_deg.unwrap() };
        let err = local.latlon_to_local(got).unwrap();
        let want_local = local.latlon_to_local(want).unwrap();
        let d = ((err[0] - want_local[0]).powi(2) + (err[1] - want_local[1]).powi(2)).sqrt();
        assert!(d < 1e-3, "position error {d} m");
        assert!((fix.height_m.unwrap() - 60.0).abs() < 1e-3);
        // Exact pairs leave no pixel noise: the covariance is the floor of one 0.5 m tile pixel.
        let [[ee, en], [ne, nn]] = fix.covariance_en_m2.unwrap();
        for (got, want) in [(ee, 0.25), (nn, 0.25), (en, 0.0), (ne, 0.0)] {
            assert!((got - want).abs() < 1e-6, "{:?}", fix.covariance_en_m2);
        }
        assert_eq!(fix.top_tiles, vec![0, 1]);
        let p = fix.position_crs.unwrap();
        let c = tiles[0].transform.pixel_to_crs(tiles[0].centre_pixel());
        assert_eq!(p.crs, Crs::Utm(u.zone));
        assert!((p.x - (c[0] + 35.0)).abs() < 1e-3 && (p.y - (c[1] - 12.0)).abs() < 1e-3, "{p:?}");
    }

    #[test]
    fn the_fix_depends_on_the_pooled_candidates_and_not_on_their_order() {
        let u = to_utm(LatLon { lat_deg: 46.8426, lon_deg: -91.9945 }).unwrap();
        let tiles: Vec<TileGeoref> = ["e", "c", "a", "d", "b"]
            .iter()
            .enumerate()
            .map(|(i, n)| {
                tile(n, u.zone, u.easting_m - 120.0 + 40.0 * i as f64, u.northing_m + 90.0)
            })
            .collect();
        let camera = Camera::from_hfov(1000, 750, 70.0).unwrap();
        let frame = GroundFrame::centred_on(&tiles[0]).unwrap();
        let pose = nadir_pose([30.0, -20.0, 60.0]);
        let mut ranked = seen_by(&tiles, &frame, &pose, &camera, 40, |k| {
            [20.0 + 9.0 * k as f64, 30.0 + (k * 53 % 340) as f64]
        });
        // A third of each tile's pairs are wrong, so RANSAC's samples matter.
        for (t, c) in ranked.iter_mut().enumerate() {
            for (k, p) in c.inliers.iter_mut().enumerate().filter(|(k, _)| k % 3 == t % 3) {
                p.tile_px = [(k * 71 % 400) as f64, (k * 29 % 400) as f64];
            }
        }
        let params = PositionParams::default();
        let fix = estimate_position(&ranked, &tiles, &camera, &params).unwrap();
        assert_eq!(fix.status, EstimateStatus::Localized, "{fix}");
        for order in [[4, 3, 2, 1, 0], [2, 0, 4, 1, 3]] {
            let permuted: Vec<RankedCandidate> = order.iter().map(|&i| ranked[i].clone()).collect();
            let other = estimate_position(&permuted, &tiles, &camera, &params).unwrap();
            assert_eq!(
                (other.lat_deg, other.lon_deg, other.height_m, other.inliers, other.rmse_px),
                (fix.lat_deg, fix.lon_deg, fix.height_m, fix.inliers, fix.rmse_px),
                "order {order:?}"
            );
        }
    }

    #[test]
    fn tiles_agree_with_the_pose_they_were_seen_by_and_not_with_another() {
        let (_, mut tiles, camera, frame) = two_tiles(100.0);
        tiles.push(local_tile("l", 0.0, 0.0));
        let px = |k: usize| [13.0 + 6.5 * k as f64, 17.0 + (k * 37 % 380) as f64];
        let geo = &tiles[..2];
        let ranked = seen_by(geo, &frame, &nadir_pose([35.0, -12.0, 60.0]), &camera, 60, px);
        let fix = estimate_position(&ranked, geo, &camera, &PositionParams::default()).unwrap();
        assert_eq!(fix.status, EstimateStatus::Localized, "{fix}");
        for c in &ranked {
            assert_eq!(fix.agreeing_inliers(c, &tiles, &camera).unwrap(), Some(c.inliers.len()));
        }
        // Tile a seen from 40 m further east: the same pixels, other ground.
        let elsewhere = seen_by(geo, &frame, &nadir_pose([75.0, -12.0, 60.0]), &camera, 60, px);
        assert!(!elsewhere[0].inliers.is_empty());
        assert_eq!(fix.agreeing_inliers(&elsewhere[0], &tiles, &camera).unwrap(), Some(0));
        // A tile that cannot be expressed in the fix's frame cannot agree.
        let mut local = elsewhere[0].clone();
        local.tile = 2;
        assert_eq!(fix.agreeing_inliers(&local, &tiles, &camera).unwrap(), None);
        // No pose, no agreement; an unknown tile id is the caller's error.
        let none = PositionEstimate::not_localized("test");
        assert_eq!(none.agreeing_inliers(&ranked[0], &tiles, &camera).unwrap(), Some(0));
        local.tile = 9;
        let e = fix.agreeing_inliers(&local, &tiles, &camera).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::BadInput, "{e}");
    }

    /// A 0.2 m/px, 500 px tile of a local metric CRS whose top-left corner is at `(x0, y0)`.
    fn local_tile(name: &str, x0: f64, y0: f64) -> TileGeoref {
        TileGeoref {
            name: name.into(),
            width: 500,
            height: 500,
            transform: GeoTransform {
                crs: Crs::LocalMetric,
                origin_x: x0,
                origin_y: y0,
                pixel_width: 0.2,
                pixel_height: 0.2,
            },
        }
    }

    #[test]
    fn local_metric_tiles_give_crs_metres_and_rotation_but_no_latlon() {
        let tiles = vec![local_tile("a", -90.0, 90.0), local_tile("b", 10.0, 90.0)];
        let frame = GroundFrame::centred_on(&tiles[0]).unwrap();
        assert_eq!(frame, GroundFrame::Unanchored { origin: [-40.0, 40.0] });
        assert_eq!(frame.local_to_latlon([1.0, 2.0]).unwrap(), None);
        let camera = Camera::from_hfov(1000, 750, 70.0).unwrap();
        // Camera 45 m above local (-30, 25): frame coordinates (10, -15).
        let pose = nadir_pose([10.0, -15.0, 45.0]);
        let ranked = seen_by(&tiles, &frame, &pose, &camera, 80, |k| {
            [6.0 * k as f64 + 3.0, (k * 53 % 490) as f64]
        });
        let fix = estimate_position(&ranked, &tiles, &camera, &PositionParams::default()).unwrap();
        assert_eq!(fix.status, EstimateStatus::Localized, "{fix}");
        assert_eq!((fix.lat_deg, fix.lon_deg, &fix.footprint_latlon), (None, None, &None));
        let p = fix.position_crs.unwrap();
        assert_eq!(p.crs, Crs::LocalMetric);
        assert!((p.x + 30.0).abs() < 1e-3 && (p.y - 25.0).abs() < 1e-3, "{p:?}");
        assert!((fix.height_m.unwrap() - 45.0).abs() < 1e-3);
        let r = fix.rotation_w2c.unwrap();
        for (i, row) in r.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - pose.rotation[(i, j)]).abs() < 1e-6, "R[{i}][{j}] = {v}");
            }
        }
    }

    #[test]
    fn local_and_geographic_tiles_do_not_mix_in_one_frame() {
        let u = to_utm(LatLon { lat_deg: 46.8426, lon_deg: -91.9945 }).unwrap();
        let utm = tile("u", u.zone, u.easting_m, u.northing_m);
        let local = local_tile("l", 0.0, 0.0);
        let geo = GroundFrame::centred_on(&utm).unwrap();
        let unanchored = GroundFrame::centred_on(&local).unwrap();
        for (f, t) in [(geo, &local), (unanchored, &utm)] {
            let e = f.pixel_to_local(t, [0.0, 0.0]).unwrap_err();
            assert_eq!(e.kind(), crate::ErrorKind::Unsupported, "{e}");
        }
    }

    #[test]
    fn no_support_is_not_localized_and_weak_support_falls_back() {
        let ll = LatLon { lat_deg: 60.4, lon_deg: 22.46 };
        let u = to_utm(ll).unwrap();
        let tiles = vec![tile("a", u.zone, u.easting_m, u.northing_m)];
        let camera = Camera::from_hfov(800, 600, 70.0).unwrap();
        let empty = RankedCandidate {
            tile: 0,
            global_rank: 0,
            matches: 0,
            score: f64::INFINITY,
            inliers: vec![],
            transform: None,
        };
        let fix = estimate_position(
            std::slice::from_ref(&empty),
            &tiles,
            &camera,
            &PositionParams::default(),
        )
        .unwrap();
        assert_eq!(fix.status, EstimateStatus::NotLocalized);
        assert!(fix.lat_deg.is_none());

        let few = RankedCandidate {
            inliers: (0..3)
                .map(|k| InlierPair {
                    query_kp: k,
                    tile_kp: k,
                    query_px: [100.0 * k as f64, 50.0],
                    tile_px: [10.0 * k as f64, 40.0],
                })
                .collect(),
            ..empty
        };
        let fix = estimate_position(&[few], &tiles, &camera, &PositionParams::default()).unwrap();
        assert_eq!(fix.status, EstimateStatus::Fallback);
        let c = tiles[0].centre_latlon().unwrap();
        assert_eq!((fix.lat_deg, fix.lon_deg), (Some(c.lat_deg), Some(c.lon_deg)));
        assert!(fix.reason.unwrap().contains("too few"));
    }

    #[test]
    fn unknown_tile_id_is_bad_input() {
        let camera = Camera::from_hfov(800, 600, 70.0).unwrap();
        let c = RankedCandidate {
            tile: 7,
            global_rank: 0,
            matches: 1,
            score: 1.0,
            inliers: vec![InlierPair {
                query_kp: 0,
                tile_kp: 0,
                query_px: [1.0, 1.0],
                tile_px: [1.0, 1.0],
            }],
            transform: None,
        };
        let e = estimate_position(&[c], &[], &camera, &PositionParams::default()).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::BadInput);
    }
}

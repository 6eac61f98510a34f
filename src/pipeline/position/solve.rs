//! The pose solve: pooled candidates (or explicit correspondences) → PnP →
//! a [`PositionEstimate`].

use crate::error::{Result, ResultExt};
use crate::geo::georef::{Crs, TileGeoref};
use crate::geo::projection::LocalFrame;
use crate::geometry::pnp::nadir::solve_nadir_pnp;
use crate::geometry::pnp::{solve_planar_pnp, Correspondence, PnpOutcome};
use crate::imagery::camera::Camera;
use crate::pipeline::rerank::RankedCandidate;

use super::estimate::{
    CrsPosition, EstimateStatus, GroundCorrespondence, PositionEstimate, SolvedPose,
};
use super::frame::{georef_of, GroundFrame};
use super::params::{PoseModel, PositionParams};
use super::pool::{canonical_order, lift_pairs, merge_duplicates};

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

//! Stage 5: the run's [`LocateReport`].

use crate::geo::projection::LatLon;
use crate::pipeline::localize::photo::PhotoGeometry;
use crate::pipeline::localize::places::horizontal_distance_m;
use crate::pipeline::localize::report::{
    GlobalHit, LocateReport, LocateStatus, PhotoGps, StageTimings, TileMatches, TopCandidate,
    ViewReport, MAX_REPORTED_MATCHES,
};
use crate::pipeline::position::EstimateStatus;
use crate::pipeline::rerank::RankedCandidate;
use crate::pipeline::retrieval::Retrieved;

use super::pose::{PlaceFix, Solved};
use super::rerank::Reranked;
use super::{ViewSet, ViewsRun};

impl ViewsRun<'_> {
    /// Stage 5: the report of the run (its `views` left empty, see
    /// [`ViewsRun::view_reports`]; `notes` are the caller's).
    pub(super) fn report(
        &self,
        reranked: &Reranked,
        solved: Solved,
        hits: &[Retrieved],
        timings_ms: StageTimings,
    ) -> LocateReport {
        let Solved { fix: place, places, pose_model } = solved;
        let PlaceFix { estimate: fix, rival, confirming_tiles, competing_tiles } = place;
        let PhotoGeometry { camera, intrinsics, lens, photo_gsd_m } = *self.geometry;
        let localized = fix.status == EstimateStatus::Localized;
        let (lat, lon) = if localized { (fix.lat_deg, fix.lon_deg) } else { (None, None) };
        let photo_gps = self.photo.metadata.gps.map(|g| PhotoGps {
            lat: g.lat_deg,
            lon: g.lon_deg,
            alt_m: g.altitude_m,
        });
        let approximate = match (fix.status, fix.lat_deg, fix.lon_deg) {
            (EstimateStatus::Fallback, Some(a), Some(b)) => Some([a, b]),
            _ => None,
        };
        LocateReport {
            status: LocateStatus::from(fix.status),
            reason: if localized { None } else { fix.reason.clone() },
            lat,
            lon,
            position_crs: fix.position_crs.filter(|_| localized),
            rotation_w2c: fix.rotation_w2c.filter(|_| localized),
            height_m: fix.height_m.filter(|_| localized),
            heading_deg: fix.heading_deg.filter(|_| localized),
            tilt_deg: fix.tilt_deg.filter(|_| localized),
            pose_model,
            inliers: fix.inliers,
            correspondences: fix.correspondences,
            rmse_px: fix.rmse_px,
            pnp_threshold_px: fix.solved.as_ref().map(|s| s.threshold_px).filter(|_| localized),
            covariance_m2: fix.covariance_en_m2.filter(|_| localized),
            footprint: fix.footprint_latlon.clone().filter(|_| localized),
            approximate,
            top5: self.top_candidates(&reranked.ranked),
            best_tile_matches: self.best_tile_matches(&reranked.ranked),
            places,
            rival,
            confirming_tiles,
            competing_tiles,
            global_top50: hits
                .iter()
                .enumerate()
                .map(|(rank, h)| GlobalHit { tile_id: h.tile, rank, distance: h.distance })
                .collect(),
            captured: self.photo.metadata.captured(),
            photo_gps,
            gps_error_m: gps_error_m(lat, lon, photo_gps),
            views: Vec::new(),
            camera,
            intrinsics,
            distortion: lens.map(|l| l.distortion),
            notes: Vec::new(),
            photo_gsd_m,
            timings_ms,
        }
    }

    /// The reranked top-N as reported.
    fn top_candidates(&self, ranked: &[(RankedCandidate, f64)]) -> Vec<TopCandidate> {
        ranked
            .iter()
            .take(self.opts.position.candidates)
            .enumerate()
            .map(|(rank, (c, rot))| TopCandidate {
                tile_id: c.tile,
                name: self.loc.tile_name(c.tile),
                rank,
                global_rank: c.global_rank,
                score: c.score,
                inliers: c.inliers.len(),
                matches: c.matches,
                rotation_deg: *rot,
            })
            .collect()
    }

    /// The RANSAC inliers of the reranked top-1 tile, when it has any.
    fn best_tile_matches(&self, ranked: &[(RankedCandidate, f64)]) -> Option<TileMatches> {
        let (c, _) = ranked.first().filter(|(c, _)| !c.inliers.is_empty())?;
        let pairs = c
            .inliers
            .iter()
            .take(MAX_REPORTED_MATCHES)
            .map(|p| [p.query_px[0], p.query_px[1], p.tile_px[0], p.tile_px[1]])
            .collect();
        Some(TileMatches { tile_id: c.tile, name: self.loc.tile_name(c.tile), pairs })
    }

    /// The views of the view sets `sets` this run used.
    pub(super) fn view_reports(&self, views: &[ViewSet], sets: &[usize]) -> Vec<ViewReport> {
        sets.iter()
            .filter_map(|&si| views.get(si))
            .flat_map(|set| set.iter().take(self.rotations.len()))
            .map(|(v, f)| ViewReport {
                rotation_deg: v.rotation_deg,
                scale: v.scale,
                keypoints: f.keypoints.len(),
            })
            .collect()
    }
}

/// Horizontal distance between the position `(lat, lon)` and the photo's
/// own GNSS, metres, when both exist.
fn gps_error_m(lat: Option<f64>, lon: Option<f64>, gps: Option<PhotoGps>) -> Option<f64> {
    match (lat, lon, gps) {
        (Some(a), Some(b), Some(g)) => horizontal_distance_m(
            LatLon { lat_deg: a, lon_deg: b },
            LatLon { lat_deg: g.lat, lon_deg: g.lon },
        ),
        _ => None,
    }
}

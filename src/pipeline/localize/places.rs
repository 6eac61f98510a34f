//! Places among the reranked tiles: tiles within [`POOL_RADIUS_M`] of each
//! other pool their inliers into one pose, and every reranked tile is
//! checked against a pose (confirming tiles, the strongest rival).

use std::collections::HashMap;

use crate::error::{Error, Result};
use crate::geo::georef::Crs;
use crate::geo::projection::{to_utm, LatLon};
use crate::imagery::camera::Camera;
use crate::pipeline::position::PositionEstimate;
use crate::pipeline::rerank::RankedCandidate;

use super::report::RivalReport;
use super::Localizer;

/// Candidates pool their inliers into one pose only when their tiles lie
/// within this distance (metres) of the best supported tile.
pub const POOL_RADIUS_M: f64 = 1000.0;

/// Pooled pairs of one photo keypoint whose ground points lie within this
/// many tile feature cells (stride [`crate::features::keypoints::TEST_STRIDE`] network pixels at the
/// pooled tiles' network GSD; 0.7 m for Brighton's 40 m tiles) are one observation:
/// overlapping tiles detect the same ground feature to within about a cell
/// ([`crate::pipeline::position::merge_duplicates`]).
pub const DUPLICATE_RADIUS_CELLS: f64 = 1.0;

/// How the reranked tiles stand to a fix ([`Localizer::support_for`]).
#[derive(Clone, Debug, Default)]
pub(super) struct Support {
    /// The strongest rival, see [`RivalReport`].
    pub rival: Option<RivalReport>,
    /// Tiles that confirm the fix on their own ([`super::MIN_CONFIRMING_TILES`]).
    pub confirming: usize,
    /// The most RANSAC inliers of a tile that mostly agrees with the fix.
    pub strongest_agreeing: usize,
    /// `(inliers, [east, north] m)` of every tile whose RANSAC inliers
    /// mostly contradict the fix: its consensus size, and how far from the
    /// fix it puts the photo.
    pub competing: Vec<(usize, [f64; 2])>,
}

impl Localizer {
    /// Whether tile `b` lies within [`POOL_RADIUS_M`] of tile `a` (tiles of
    /// frames that cannot be compared are not).
    pub(super) fn same_place(&self, a: usize, b: usize) -> Result<bool> {
        Ok(self.tile_distance_m(a, b)?.is_some_and(|d| d <= POOL_RADIUS_M))
    }

    /// The best-ranked supported tile of each place among `top`, in rank
    /// order: a supported tile more than [`POOL_RADIUS_M`] from every
    /// earlier anchor (or not comparable with it) starts a new place.
    pub(super) fn place_anchors(&self, top: &[RankedCandidate]) -> Result<Vec<usize>> {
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
    /// ([`PositionEstimate::agreeing_inliers`]), or, failing that, does so for the tile's
    /// consensus under the priors in `confirmers` ([`super::RerankPrior`]) — the
    /// strongest rival, the tile with the most (free) RANSAC inliers of which
    /// fewer than half agree (evidence for another place or orientation), and
    /// every such tile with at least `min_agreeing` inliers and where it puts
    /// the photo ([`Support::competing`]). A fix without a pose has none of them.
    pub(super) fn support_for(
        &self,
        fix: &PositionEstimate,
        ranked: &[(RankedCandidate, f64)],
        confirmers: &HashMap<usize, RankedCandidate>,
        camera: &Camera,
        min_agreeing: usize,
    ) -> Result<Support> {
        let mut support = Support::default();
        if fix.solved.is_none() {
            return Ok(support);
        }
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
            support.confirming += usize::from(confirms);
            if mostly {
                support.strongest_agreeing = support.strongest_agreeing.max(c.inliers.len());
            }
            if c.inliers.is_empty() || mostly {
                continue;
            }
            let offset_m = fix.candidate_offset_m(c, &self.georefs, camera)?;
            if let Some(d) = offset_m.filter(|_| c.inliers.len() >= min_agreeing) {
                support.competing.push((c.inliers.len(), d));
            }
            if support.rival.as_ref().is_none_or(|r| c.inliers.len() > r.inliers) {
                support.rival = Some(RivalReport {
                    name: self.tile_name(c.tile),
                    inliers: c.inliers.len(),
                    agreeing,
                    offset_m,
                });
            }
        }
        Ok(support)
    }

    /// `top` with the inliers of every candidate whose tile lies more than
    /// [`POOL_RADIUS_M`] from tile `anchor` dropped: one photo shows one
    /// place, and tiles of another region cannot even be expressed in the
    /// pose's local frame.
    pub(super) fn pooled_around(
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
    pub(super) fn tile_distance_m(&self, a: usize, b: usize) -> Result<Option<f64>> {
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

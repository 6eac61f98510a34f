//! Stage 4: one pooled PnP per place among the reranked top-N, after the trust checks.

use std::collections::HashMap;

use crate::error::Result;
use crate::features::keypoints::TEST_STRIDE;
use crate::geometry::pnp::nadir::NadirPrior;
use crate::imagery::lens::Lens;
use crate::parallel::Offload;
use crate::pipeline::localize::options::RerankPrior;
use crate::pipeline::localize::photo::is_nadir;
use crate::pipeline::localize::places::DUPLICATE_RADIUS_CELLS;
use crate::pipeline::localize::report::{PlaceReport, RivalReport};
use crate::pipeline::localize::trust::{
    check_confirmation, check_heading, check_height, widen_for_competitors,
};
use crate::pipeline::position::{
    estimate_position, EstimateStatus, PoseModel, PositionEstimate, PositionParams,
};
use crate::pipeline::rerank::RankedCandidate;

use super::rerank::Reranked;
use super::{QuerySet, ViewsRun};

/// One place's pose after the trust checks, with its strongest rival, its
/// confirming tiles and the competing tiles that widened its covariance.
pub(super) struct PlaceFix {
    pub(super) estimate: PositionEstimate,
    pub(super) rival: Option<RivalReport>,
    pub(super) confirming_tiles: usize,
    pub(super) competing_tiles: usize,
}

/// The pose stage's answer: the winning place's fix and every place's pose.
pub(super) struct Solved {
    pub(super) fix: PlaceFix,
    pub(super) places: Vec<PlaceReport>,
    pub(super) pose_model: PoseModel,
}

impl<'a> ViewsRun<'a> {
    /// The pose settings every place shares: the photo's priors, its pose
    /// model, the dewarped photo's corners.
    fn base_params(&self) -> PositionParams {
        let nadir = self.opts.prior.nadir_prior && is_nadir(self.photo);
        PositionParams {
            prior: NadirPrior {
                height_range_m: self.priors.height_range,
                heading_axis_deg: self.priors.heading_axis,
            },
            pose_model: if nadir { PoseModel::Nadir } else { PoseModel::General },
            image_corners_px: self.geometry.lens.as_ref().and_then(Lens::ideal_corners),
            ..self.opts.position.clone()
        }
    }

    /// `base` for the pool `candidates`: a level's pixel thresholds and
    /// duplicate radius follow its own scale.
    fn params_for(
        &self,
        candidates: &[RankedCandidate],
        base: &PositionParams,
    ) -> Result<PositionParams> {
        let (scale, gsd_m) =
            self.loc.coarsest_level(candidates, &self.set_scales, |l| self.set_of(l))?;
        Ok(PositionParams {
            photo_px_per_feature_px: Some(1.0 / scale),
            merge_radius_m: self
                .opts
                .position
                .merge_radius_m
                .or(Some(DUPLICATE_RADIUS_CELLS * TEST_STRIDE * gsd_m)),
            ..base.clone()
        })
    }

    /// Stage 4: one pooled PnP per place among the top-N (tiles within
    /// [`crate::pipeline::localize::POOL_RADIUS_M`] of the place's best-ranked supported tile):
    /// a multi-region bundle can put a tile of another region first on a
    /// handful of chance inliers. The place whose pose is trusted with the
    /// most inliers wins; with none trusted, the top-1 place's answer.
    pub(super) async fn solve_places(
        &self,
        queries: &[QuerySet<'_>],
        reranked: &Reranked,
        offload: Option<&dyn Offload>,
    ) -> Result<Solved> {
        let base = self.base_params();
        let top: Vec<RankedCandidate> = reranked
            .ranked
            .iter()
            .take(self.opts.position.candidates)
            .map(|(c, _)| c.clone())
            .collect();
        let mut best: Option<PlaceFix> = None;
        let mut places = Vec::new();
        let mut confirmers: HashMap<usize, RankedCandidate> = HashMap::new();
        for anchor in self.loc.place_anchors(&top)? {
            let p = self
                .solve_place(anchor, &top, (queries, reranked), &mut confirmers, &base, offload)
                .await?;
            places.push(self.place_report(anchor, &p.estimate));
            let (f, b) = (&p.estimate, best.as_ref().map(|b| &b.estimate));
            let wins = b.is_none_or(|b| {
                f.status == EstimateStatus::Localized
                    && (b.status != EstimateStatus::Localized || f.inliers > b.inliers)
            });
            if wins {
                best = Some(p);
            }
        }
        let camera = &self.geometry.camera;
        let fix = match best {
            Some(f) => f,
            None => {
                let params = self.params_for(&top, &base)?;
                PlaceFix {
                    estimate: estimate_position(&top, &self.loc.georefs, camera, &params)?,
                    rival: None,
                    confirming_tiles: 0,
                    competing_tiles: 0,
                }
            }
        };
        Ok(Solved { fix, places, pose_model: base.pose_model })
    }

    /// The pose of the place of tile `anchor` among `top`, after the trust
    /// checks and with its covariance widened by the competing tiles;
    /// `confirmers` caches the tiles' consensus under the priors.
    async fn solve_place(
        &self,
        anchor: usize,
        top: &[RankedCandidate],
        (queries, reranked): (&[QuerySet<'_>], &Reranked),
        confirmers: &mut HashMap<usize, RankedCandidate>,
        base: &PositionParams,
        offload: Option<&dyn Offload>,
    ) -> Result<PlaceFix> {
        let (loc, opts, camera) = (self.loc, self.opts, &self.geometry.camera);
        let ranked = &reranked.ranked;
        let min_agreeing = opts.trust.min_candidate_inliers;
        let candidates = loc.pooled_around(top.to_vec(), anchor)?;
        let params = self.params_for(&candidates, base)?;
        let mut f = estimate_position(&candidates, &loc.georefs, camera, &params)?;
        check_height(&mut f, self.priors.recorded.filter(|_| opts.trust.height_veto));
        check_heading(&mut f, self.priors.heading_axis);
        let mut support = loc.support_for(&f, ranked, confirmers, camera, min_agreeing)?;
        let short = f.status == EstimateStatus::Localized
            && support.confirming < opts.trust.min_confirming_tiles;
        if short && opts.prior.pose_prior && opts.prior.rerank_prior == RerankPrior::Confirmation {
            let mut need = Vec::new();
            for (c, _) in ranked {
                if loc.same_place(anchor, c.tile)? && !confirmers.contains_key(&c.tile) {
                    need.push(c.tile);
                }
            }
            let views = &reranked.ranking_view;
            confirmers.extend(self.constrained(queries, views, &need, offload).await?);
            support.confirming =
                loc.support_for(&f, ranked, confirmers, camera, min_agreeing)?.confirming;
        }
        check_confirmation(&mut f, support.confirming, opts.trust.min_confirming_tiles);
        let competing_tiles = widen_for_competitors(&mut f, &support);
        Ok(PlaceFix {
            estimate: f,
            rival: support.rival,
            confirming_tiles: support.confirming,
            competing_tiles,
        })
    }

    /// The report line of the place of tile `anchor`, whose pose is `f`.
    fn place_report(&self, anchor: usize, f: &PositionEstimate) -> PlaceReport {
        PlaceReport {
            anchor: self.loc.tile_name(anchor),
            localized: f.status == EstimateStatus::Localized,
            inliers: f.inliers,
            centre: match (f.status, f.lat_deg, f.lon_deg) {
                (EstimateStatus::Localized, Some(a), Some(b)) => Some([a, b]),
                _ => None,
            },
            reason: f.reason.clone(),
        }
    }
}

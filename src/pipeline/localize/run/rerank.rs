//! Stage 3: every retrieved tile scored against its level's views, each (view, tile, rank,
//! prior) pair of a photo once ([`super::ScoreCache`]), and the confirmations under the priors.

use std::collections::HashMap;

use crate::error::{Error, Result, ResultExt};
use crate::parallel::{is_offloaded, JobKind, Offload};
use crate::pipeline::localize::observer::{Clock, Stage};
use crate::pipeline::localize::offload::{
    best_of, read_score_result, score_context, score_job, score_views, BestView,
};
use crate::pipeline::localize::options::RerankPrior;
use crate::pipeline::rerank::{RankedCandidate, TransformPrior};
use crate::pipeline::retrieval::Retrieved;

use super::{QuerySet, RankingView, ScoreKey, ViewsRun};

/// One tile to score against views of view set `si`.
#[derive(Clone, Copy, Debug)]
struct ScoreItem {
    si: usize,
    tile: usize,
    /// Its global rank (the RANSAC seed's).
    rank: usize,
    views: ItemViews,
}

impl ScoreItem {
    /// The cache key of its view `r` of its set, under the transform prior or not.
    fn key(&self, r: usize, prior: bool) -> ScoreKey {
        (self.si, self.tile, self.rank, r, prior)
    }
}

/// The views of one [`ScoreItem`] not yet scored: `(view index in its set,
/// under the transform prior)`.
#[derive(Clone, Debug)]
struct ScoreUnit {
    item: ScoreItem,
    views: Vec<(usize, bool)>,
}

/// Which views of its set score a [`ScoreItem`].
#[derive(Clone, Copy, Debug)]
enum ItemViews {
    /// The rerank: every view, or only the view that retrieved the tile
    /// (flat index, [`ViewsRun::flat`]), each with the selection prior.
    Retrieved(usize),
    /// A confirmation: view `r` only, under the priors' transform prior.
    Prior(usize),
}

/// The reranked tiles, best first, with the rotation (degrees) of the view
/// that matched each, and the view that ranked each tile.
pub(super) struct Reranked {
    pub(super) ranked: Vec<(RankedCandidate, f64)>,
    pub(super) ranking_view: HashMap<usize, RankingView>,
}

impl<'a> ViewsRun<'a> {
    /// The prior on a view (scale, turn) → tile transform of a tile of
    /// `tile_size` pixels; `None` when it has no part.
    fn prior_for(
        &self,
        view_scale: f64,
        rotation_deg: f64,
        tile_size: (u32, u32),
    ) -> Option<TransformPrior> {
        let input = self.loc.extractor.input_size();
        let per_tile_px = (f64::from(input.0) / f64::from(tile_size.0.max(1))
            * (f64::from(input.1) / f64::from(tile_size.1.max(1))))
        .sqrt();
        let p = TransformPrior {
            scale: self.priors.scale_ratios.map(|r| (view_scale / per_tile_px, r)),
            rotation_deg: self.priors.turn_tolerance.map(|tol| (rotation_deg, tol)),
        };
        (p.scale.is_some() || p.rotation_deg.is_some()).then_some(p)
    }

    /// Stage 3: every retrieved tile scored against its level's views (or
    /// only the view that retrieved it), best first.
    pub(super) async fn rerank(
        &self,
        clock: &mut Clock<'_>,
        queries: &[QuerySet<'_>],
        hits: &[Retrieved],
        offload: Option<&dyn Offload>,
    ) -> Result<Reranked> {
        let items = hits
            .iter()
            .enumerate()
            .map(|(rank, hit)| {
                let si = self.set_of(self.loc.level_of(hit.tile)?);
                Ok(ScoreItem { si, tile: hit.tile, rank, views: ItemViews::Retrieved(hit.view) })
            })
            .collect::<Result<Vec<_>>>()?;
        let scored = self.score_items(Some(clock), queries, &items, offload).await?;
        let mut ranked: Vec<(RankedCandidate, f64)> = Vec::with_capacity(hits.len());
        let mut ranking_view: HashMap<usize, RankingView> = HashMap::new();
        for (item, b) in items.iter().zip(scored) {
            if let Some((c, rotation_deg, r)) = b {
                ranking_view.insert(item.tile, (item.si, r, item.rank));
                ranked.push((c, rotation_deg));
            }
        }
        ranked.sort_by(|a, b| self.opts.rerank.score.best_first(a.0.score, b.0.score));
        Ok(Reranked { ranked, ranking_view })
    }

    /// Each of `items` scored: its best view ([`best_of`]) among the
    /// candidates of its views, each (view, tile) pair scored once per photo
    /// ([`super::ScoreCache`]). The pairs not yet scored are computed `threads` at a
    /// time and shared with `offload`'s helpers. With a `clock`, progress is
    /// reported as [`Stage::Rerank`].
    async fn score_items(
        &self,
        clock: Option<&mut Clock<'_>>,
        queries: &[QuerySet<'_>],
        items: &[ScoreItem],
        offload: Option<&dyn Offload>,
    ) -> Result<Vec<Option<BestView>>> {
        let views: Vec<Vec<(usize, bool)>> = items.iter().map(|it| self.views_of(it)).collect();
        let units = {
            let cache = self.cache()?;
            let missing = |(it, v): (&ScoreItem, &Vec<(usize, bool)>)| {
                let views: Vec<(usize, bool)> = v
                    .iter()
                    .copied()
                    .filter(|&(r, p)| !cache.contains_key(&it.key(r, p)))
                    .collect();
                (!views.is_empty()).then_some(ScoreUnit { item: *it, views })
            };
            items.iter().zip(&views).filter_map(missing).collect::<Vec<_>>()
        };
        let scored = self.score_units(clock, queries, &units, offload).await?;
        let mut cache = self.cache()?;
        for (u, candidates) in units.iter().zip(scored) {
            for (&(r, p), c) in u.views.iter().zip(candidates) {
                cache.insert(u.item.key(r, p), c);
            }
        }
        let score = self.opts.rerank.score;
        let best = |(it, v): (&ScoreItem, &Vec<(usize, bool)>)| -> Result<Option<BestView>> {
            let set = queries.get(it.si).ok_or_else(|| Error::internal("rerank", "no view set"))?;
            let mut found = Vec::with_capacity(v.len());
            for &(r, p) in v {
                let c = cache
                    .get(&it.key(r, p))
                    .ok_or_else(|| Error::internal("rerank", "a tile was not scored"))?;
                let rotation_deg =
                    set.get(r).ok_or_else(|| Error::internal("rerank", "no such view"))?.0;
                found.push((c.clone(), rotation_deg, r));
            }
            Ok(best_of(found, score))
        };
        items.iter().zip(&views).map(best).collect()
    }

    /// The photo's scored (view, tile) pairs, locked.
    fn cache(&self) -> Result<std::sync::MutexGuard<'a, HashMap<ScoreKey, RankedCandidate>>> {
        self.scores.lock().map_err(|_| Error::internal("rerank", "the score cache is poisoned"))
    }

    /// Each of `units` scored: one candidate per view, in its order;
    /// `threads` at a time here, and shared with `offload`'s helpers.
    async fn score_units(
        &self,
        mut clock: Option<&mut Clock<'_>>,
        queries: &[QuerySet<'_>],
        units: &[ScoreUnit],
        offload: Option<&dyn Offload>,
    ) -> Result<Vec<Vec<RankedCandidate>>> {
        let helpers = offload.map_or(0, |o| o.helpers());
        let remote: Vec<bool> = (0..units.len()).map(|i| is_offloaded(i, helpers)).collect();
        let pending = match offload {
            Some(o) if remote.contains(&true) => {
                let theirs: Vec<&ScoreUnit> =
                    units.iter().zip(&remote).filter(|(_, r)| **r).map(|(u, _)| u).collect();
                Some(self.submit_scores(o, queries, &theirs)?)
            }
            _ => None,
        };
        let mut scored: Vec<Option<Vec<RankedCandidate>>> = vec![None; units.len()];
        let mine: Vec<usize> = (0..units.len()).filter(|&i| !remote[i]).collect();
        let one = |&i: &usize| self.score_unit(queries, &units[i]);
        for group in mine.chunks(self.opts.threads.max(1)) {
            if let Some(c) = clock.as_deref_mut() {
                c.report(Stage::Rerank, group[0], units.len())?;
            }
            for (&i, b) in
                group.iter().zip(crate::parallel::map_in_order(group, self.opts.threads, &one))
            {
                scored[i] = Some(b?);
            }
        }
        if let Some(p) = pending {
            let theirs = p.await.and_then(|r| r.iter().map(|b| read_score_result(b)).collect());
            let theirs: Vec<Vec<RankedCandidate>> = match theirs {
                Ok(v) => v,
                // The helpers failed the batch: computed here.
                Err(_) => (0..units.len())
                    .filter(|&i| remote[i])
                    .map(|i| self.score_unit(queries, &units[i]))
                    .collect::<Result<_>>()?,
            };
            let slots = scored.iter_mut().zip(&remote).filter(|(_, r)| **r);
            for ((slot, _), b) in slots.zip(theirs) {
                *slot = Some(b);
            }
        }
        if let Some(c) = clock {
            c.report(Stage::Rerank, units.len(), units.len())?;
        }
        scored
            .into_iter()
            .map(|b| b.ok_or_else(|| Error::internal("rerank", "a tile was not scored")))
            .collect()
    }

    /// Sends `units` to `offload`'s helpers.
    fn submit_scores<'o>(
        &self,
        offload: &'o dyn Offload,
        queries: &[QuerySet<'_>],
        units: &[&ScoreUnit],
    ) -> Result<crate::parallel::OffloadFuture<'o>> {
        let (rerank, min) = (&self.opts.rerank, self.opts.trust.min_candidate_inliers);
        let context = score_context(rerank, min, queries)?;
        let mut jobs = Vec::with_capacity(units.len());
        for u in units {
            let held = self.loc.tile_features(u.item.tile)?;
            let tile = self.loc.rerank_view(&held, u.item.tile)?;
            let tries = self.tries_of(u, tile.image_size);
            jobs.push(score_job(u.item.si, (u.item.tile, u.item.rank), &tile, &tries));
        }
        Ok(offload.submit(JobKind::TileScore, context, jobs))
    }

    /// Whether the photo's priors give the tiles' RANSAC a transform prior.
    fn has_prior(&self) -> bool {
        self.priors.scale_ratios.is_some() || self.priors.turn_tolerance.is_some()
    }

    /// The views of `item`'s set that score its tile: `(view index, under
    /// the transform prior)`.
    fn views_of(&self, item: &ScoreItem) -> Vec<(usize, bool)> {
        let prior = self.has_prior();
        match item.views {
            ItemViews::Retrieved(hit_view) => {
                let selection = prior && self.opts.prior.rerank_prior == RerankPrior::Selection;
                let all = self.opts.view.rerank_all_views;
                (0..self.rotations.len())
                    .filter(|&r| all || self.flat(item.si, r) == hit_view)
                    .map(|r| (r, selection))
                    .collect()
            }
            ItemViews::Prior(r) if prior && r < self.rotations.len() => vec![(r, true)],
            ItemViews::Prior(_) => Vec::new(),
        }
    }

    /// `unit`'s views with their transform priors, for its tile of
    /// `tile_size` pixels.
    fn tries_of(
        &self,
        unit: &ScoreUnit,
        tile_size: (u32, u32),
    ) -> Vec<(usize, Option<TransformPrior>)> {
        let view_scale = self.set_scales.get(unit.item.si).copied().unwrap_or(0.0);
        let prior = |r: usize| {
            let rot = self.rotations.get(r)?;
            self.prior_for(view_scale, *rot, tile_size)
        };
        unit.views.iter().map(|&(r, p)| (r, if p { prior(r) } else { None })).collect()
    }

    /// `unit`'s tile scored against each of its views, in order.
    fn score_unit(
        &self,
        queries: &[QuerySet<'_>],
        unit: &ScoreUnit,
    ) -> Result<Vec<RankedCandidate>> {
        let ScoreItem { si, tile: id, rank, .. } = unit.item;
        let set = queries.get(si).ok_or_else(|| Error::internal("rerank", "no view set"))?;
        let held = self.loc.tile_features(id)?;
        let tile = self.loc.rerank_view(&held, id)?;
        let tries = self.tries_of(unit, tile.image_size);
        let (rerank, min) = (&self.opts.rerank, self.opts.trust.min_candidate_inliers);
        score_views(set, &tile, (id, rank), &tries, rerank, min)
            .with_context(|| format!("tile {}", self.loc.tile_name(id)))
    }

    /// The consensus of each of `tiles` among the transforms the priors
    /// admit, from the view that ranked it (none without priors); computed
    /// only for an estimate that the free consensus leaves short of
    /// confirmations.
    pub(super) async fn constrained(
        &self,
        queries: &[QuerySet<'_>],
        ranking_view: &HashMap<usize, RankingView>,
        tiles: &[usize],
        offload: Option<&dyn Offload>,
    ) -> Result<Vec<(usize, RankedCandidate)>> {
        let items: Vec<ScoreItem> = tiles
            .iter()
            .filter_map(|t| ranking_view.get(t).map(|&(si, r, rank)| (t, si, r, rank)))
            .map(|(&tile, si, r, rank)| ScoreItem { si, tile, rank, views: ItemViews::Prior(r) })
            .collect();
        let scored = self.score_items(None, queries, &items, offload).await?;
        Ok(items.iter().zip(scored).filter_map(|(it, b)| b.map(|(c, ..)| (it.tile, c))).collect())
    }
}

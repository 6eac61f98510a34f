//! One pass of the pipeline over one set of query views, stage by stage:
//! describe the views → global retrieval → rerank → one pooled pose per
//! place → the report.

use std::collections::HashMap;

use crate::error::{Error, Result, ResultExt};
use crate::features::extractor::{covering_features, view_features, ImageFeatures};
use crate::features::keypoints::TEST_STRIDE;
use crate::features::views::{ShrunkPhoto, View};
use crate::geo::projection::LatLon;
use crate::geometry::pnp::nadir::NadirPrior;
use crate::imagery::lens::Lens;
use crate::imagery::photo::Photo;
use crate::parallel::{is_offloaded, JobKind, Offload};
use crate::pipeline::position::{
    estimate_position, EstimateStatus, PoseModel, PositionEstimate, PositionParams,
};
use crate::pipeline::rerank::{LocalFeatures, RankedCandidate, TransformPrior};
use crate::pipeline::retrieval::{top_k, Retrieved};

use super::observer::{Clock, Stage};
use super::offload::{
    best_of, network_context, network_job, read_network_result, read_score_result, score_context,
    score_job, score_views, BestView, QueryView,
};
use super::options::{LocateOptions, RerankPrior, RotationSearch};
use super::photo::{is_nadir, relative_altitude_m, yaw_deg, PhotoGeometry};
use super::places::{horizontal_distance_m, DUPLICATE_RADIUS_CELLS};
use super::report::{
    GlobalHit, LocateReport, LocateStatus, PhotoGps, PlaceReport, RivalReport, StageTimings,
    TileMatches, TopCandidate, ViewReport, MAX_REPORTED_MATCHES,
};
use super::trust::HEADING_PRIOR_TOLERANCE_DEG;
use super::trust::{
    check_confirmation, check_heading, check_height, plausible_heights_m, widen_for_competitors,
};
use super::Localizer;

/// The views of one view set (one scale), each with its network features;
/// a prefix of the rotation search's rotations.
pub(super) type ViewSet = Vec<(View, ImageFeatures)>;

/// A view set's views as the rerank reads them: `(rotation in degrees, features)`.
type QuerySet<'v> = Vec<QueryView<'v>>;

/// The view that ranked a tile: `(view set, view, global rank)`.
type RankingView = (usize, usize, usize);

/// One tile to score against views of view set `si`.
#[derive(Clone, Copy, Debug)]
struct ScoreItem {
    si: usize,
    tile: usize,
    /// Its global rank (the RANSAC seed's).
    rank: usize,
    views: ItemViews,
}

/// The views of one [`ScoreItem`] not yet scored: `(view index in its set,
/// under the transform prior)`.
#[derive(Clone, Debug)]
struct ScoreUnit {
    item: ScoreItem,
    views: Vec<(usize, bool)>,
}

/// A scored (view, tile) pair: `(view set, tile id, the tile's global rank,
/// view index in the set, under the transform prior)`.
pub(super) type ScoreKey = (usize, usize, usize, usize, bool);

/// The candidates of every (view, tile) pair a photo's view sets have
/// scored. A candidate depends only on the view, the tile, its global rank
/// (the seed of its RANSAC, [`crate::pipeline::rerank::candidate_seed`]) and
/// the prior, and a later view set of the photo holds the earlier one's
/// views with the same features, so a tile retrieved again at the same rank
/// is not matched again. Shared by the runs of one photo; a
/// [`std::sync::Mutex`] because the rerank scores on scoped threads.
pub(super) type ScoreCache = std::sync::Mutex<HashMap<ScoreKey, RankedCandidate>>;

/// Which views of its set score a [`ScoreItem`].
#[derive(Clone, Copy, Debug)]
enum ItemViews {
    /// The rerank: every view, or only the view that retrieved the tile
    /// (flat index, [`ViewsRun::flat`]), each with the selection prior.
    Retrieved(usize),
    /// A confirmation: view `r` only, under the priors' transform prior.
    Prior(usize),
}

/// What the photo's recorded height and yaw allow, for the pose and
/// ([`LocateOptions::prior`]) the tiles' RANSAC.
#[derive(Clone, Copy, Debug)]
struct Priors {
    /// The recorded height above take-off, metres ([`relative_altitude_m`]).
    recorded: Option<f64>,
    /// Camera heights the pose prior admits, metres.
    height_range: Option<[f64; 2]>,
    /// `(yaw axis, tolerance)` degrees the pose prior admits.
    heading_axis: Option<(f64, f64)>,
    /// Range of tile-over-view scale ratios a tile's RANSAC may use.
    scale_ratios: Option<[f64; 2]>,
    /// Largest turn (degrees) from a view's rotation a tile's RANSAC may use.
    turn_tolerance: Option<f64>,
}

/// The reranked tiles, best first, with the rotation (degrees) of the view
/// that matched each, and the view that ranked each tile.
struct Reranked {
    ranked: Vec<(RankedCandidate, f64)>,
    ranking_view: HashMap<usize, RankingView>,
}

/// One place's pose after the trust checks, with its strongest rival, its
/// confirming tiles and the competing tiles that widened its covariance.
struct PlaceFix {
    estimate: PositionEstimate,
    rival: Option<RivalReport>,
    confirming_tiles: usize,
    competing_tiles: usize,
}

/// The pose stage's answer: the winning place's fix and every place's pose.
struct Solved {
    fix: PlaceFix,
    places: Vec<PlaceReport>,
    pose_model: PoseModel,
}

/// The pipeline over the views of `rotations` at the scale levels `active`
/// (tiles of other levels take no part).
pub(super) struct ViewsRun<'a> {
    loc: &'a Localizer,
    photo: &'a Photo,
    opts: &'a LocateOptions,
    geometry: &'a PhotoGeometry,
    rotations: &'a [f64],
    active: &'a [usize],
    /// Network pixels per photo pixel of each view set: one set per scale
    /// level with a scale prior; without one the photo's short side fills
    /// the input whatever the level, so every level shares one set.
    set_scales: Vec<f64>,
    priors: Priors,
    scores: &'a ScoreCache,
}

impl<'a> ViewsRun<'a> {
    /// The run of `rotations` (degrees) at the scale levels `active`,
    /// reading and adding to the photo's `scores`.
    pub(super) fn new(
        loc: &'a Localizer,
        photo: &'a Photo,
        opts: &'a LocateOptions,
        geometry: &'a PhotoGeometry,
        (rotations, active): (&'a [f64], &'a [usize]),
        scores: &'a ScoreCache,
    ) -> Self {
        let input = loc.extractor.input_size();
        let (w, h) = photo.image.dimensions();
        let set_scales: Vec<f64> = match geometry.photo_gsd_m {
            Some(g) => loc.levels.iter().map(|l| g / l.gsd_m).collect(),
            None => vec![f64::from(input.0.min(input.1)) / f64::from(w.min(h))],
        };
        let priors = Priors::of(photo, opts, geometry.photo_gsd_m.is_some());
        ViewsRun { loc, photo, opts, geometry, rotations, active, set_scales, priors, scores }
    }

    /// The view set of scale level `level`.
    fn set_of(&self, level: usize) -> usize {
        if self.set_scales.len() > 1 {
            level
        } else {
            0
        }
    }

    /// Flat view index (as in [`Retrieved::view`] and the report) of view
    /// `r` of set `si`.
    fn flat(&self, si: usize, r: usize) -> usize {
        si * self.rotations.len() + r
    }

    /// Runs every stage; `views` caches, per view set, the views already
    /// computed for a prefix of the rotations (kept between runs). The
    /// network passes and the tiles' reranks are shared with `offload`'s
    /// helpers when it has any ready.
    ///
    /// # Errors
    /// A cancel from the observer, internal failures.
    pub(super) async fn locate(
        &self,
        clock: &mut Clock<'_>,
        views: &mut Vec<ViewSet>,
        offload: Option<&dyn Offload>,
    ) -> Result<LocateReport> {
        let sets = self.describe(clock, views, offload).await?;
        let views = &views[..];
        let t_features = clock.lap();

        clock.report(Stage::Global, 0, 1)?;
        let hits = self.retrieve(views)?;
        let t_global = clock.lap();

        let queries = self.queries(views)?;
        let reranked = self.rerank(clock, &queries, &hits, offload).await?;
        let t_rerank = clock.lap();

        clock.report(Stage::Pnp, 0, 1)?;
        let solved = self.solve_places(&queries, &reranked, offload).await?;
        let t_pnp = clock.lap();

        let timings = StageTimings {
            decode: 0.0,
            features: t_features,
            global: t_global,
            rerank: t_rerank,
            pnp: t_pnp,
            total: 0.0,
        };
        let mut report = self.report(&reranked, solved, &hits, timings);
        report.views = self.view_reports(views, &sets);
        Ok(report)
    }

    /// Stage 1: the network's features of every view the active levels
    /// need (computing only those `views` lacks). Returns the view sets used.
    async fn describe(
        &self,
        clock: &mut Clock<'_>,
        views: &mut Vec<ViewSet>,
        offload: Option<&dyn Offload>,
    ) -> Result<Vec<usize>> {
        let mut sets: Vec<usize> = self.active.iter().map(|&l| self.set_of(l)).collect();
        sets.dedup();
        views.resize_with(self.set_scales.len(), Vec::new);
        let total = self.set_scales.len() * self.rotations.len();
        for (si, (&scale, set)) in self.set_scales.iter().zip(views.iter_mut()).enumerate() {
            if !sets.contains(&si) {
                continue;
            }
            set.truncate(self.rotations.len());
            if set.len() < self.rotations.len() {
                self.describe_set(clock, (si, scale), set, total, offload).await?;
            }
        }
        Ok(sets)
    }

    /// The views of set `si` (network pixels per photo pixel `scale`) that
    /// `set` lacks, appended to it; progress counts `total` views.
    async fn describe_set(
        &self,
        clock: &mut Clock<'_>,
        (si, scale): (usize, f64),
        set: &mut ViewSet,
        total: usize,
        offload: Option<&dyn Offload>,
    ) -> Result<()> {
        let input = self.loc.extractor.input_size();
        let (w, h) = self.photo.image.dimensions();
        let shrunk = ShrunkPhoto::new(&self.photo.image, scale);
        for (i, &rot) in self.rotations.iter().enumerate().skip(set.len()) {
            clock.report(Stage::Features, si * self.rotations.len() + i, total)?;
            let view = View::new((w, h), input, scale, rot)?.with_lens(self.geometry.lens)?;
            let f = self.describe_view(&shrunk, &view, offload).await?;
            set.push((view, f));
        }
        Ok(())
    }

    /// The features of `view` of the photo: one network pass per crop of its
    /// covering with a scale prior, else of the view alone (without a scale
    /// prior the photo's short side fills the input and its central square
    /// is seen, as in the paper, spec §6.2).
    async fn describe_view(
        &self,
        shrunk: &ShrunkPhoto,
        view: &View,
        offload: Option<&dyn Offload>,
    ) -> Result<ImageFeatures> {
        let keypoints = self.opts.view.query_keypoints;
        let crops = if self.opts.view.cover_photo && self.geometry.photo_gsd_m.is_some() {
            view.covering()
        } else {
            vec![*view]
        };
        let inputs = crops
            .iter()
            .map(|c| self.loc.extractor.view_input(shrunk, c))
            .collect::<Result<Vec<_>>>()?;
        let passes = self.network_passes(&inputs, offload).await?;
        match crops.as_slice() {
            [only] => passes
                .into_iter()
                .next()
                .map(|p| view_features(only, p, keypoints))
                .ok_or_else(|| Error::internal("features", "no network pass")),
            _ => {
                let per_crop =
                    crops.iter().zip(passes).map(|(c, p)| view_features(c, p, 0)).collect();
                covering_features(&crops, per_crop, keypoints)
            }
        }
    }

    /// The network pass of each of `inputs`, in order: `threads` at a time,
    /// and shared with `offload`'s helpers.
    async fn network_passes(
        &self,
        inputs: &[Vec<f32>],
        offload: Option<&dyn Offload>,
    ) -> Result<Vec<ImageFeatures>> {
        let extractor = &self.loc.extractor;
        let one = |input: &Vec<f32>| extractor.pass(input).context("query features");
        let helpers = offload.map_or(0, |o| o.helpers());
        let remote: Vec<bool> = (0..inputs.len()).map(|i| is_offloaded(i, helpers)).collect();
        let pending = match offload {
            Some(o) if remote.contains(&true) => {
                let jobs = inputs.iter().zip(&remote).filter(|(_, r)| **r);
                let jobs = jobs.map(|(x, _)| network_job(x)).collect();
                Some(o.submit(JobKind::NetworkPass, network_context(extractor), jobs))
            }
            _ => None,
        };
        let mine: Vec<&Vec<f32>> =
            inputs.iter().zip(&remote).filter(|(_, r)| !**r).map(|(x, _)| x).collect();
        let mut local =
            crate::parallel::map_in_order(&mine, self.opts.threads, &|x| one(x)).into_iter();
        let mut theirs = match pending {
            Some(p) => {
                match p.await.and_then(|r| r.iter().map(|b| read_network_result(b)).collect()) {
                    Ok(v) => Some(Vec::into_iter(v)),
                    Err(_) => None,
                }
            }
            None => None,
        };
        let mut out = Vec::with_capacity(inputs.len());
        for (input, r) in inputs.iter().zip(&remote) {
            let f = match (r, theirs.as_mut()) {
                (false, _) => local.next(),
                (true, Some(t)) => t.next().map(Ok),
                // The helpers failed the batch: computed here.
                (true, None) => Some(one(input)),
            };
            out.push(f.ok_or_else(|| Error::internal("features", "a network pass is missing"))??);
        }
        Ok(out)
    }

    /// Stage 2: the global top-K over the active levels, each level's tiles
    /// against its own view set, nearest first (ties to the lower tile id).
    fn retrieve(&self, views: &[ViewSet]) -> Result<Vec<Retrieved>> {
        let k = self.opts.global_top_k.max(1);
        let set_globals: Vec<Vec<Vec<f32>>> =
            views.iter().map(|set| set.iter().map(|(_, f)| f.global.clone()).collect()).collect();
        let dim = self.loc.extractor.model().global_dim;
        let mut hits = Vec::new();
        for &li in self.active {
            let level = self
                .loc
                .levels
                .get(li)
                .ok_or_else(|| Error::internal("global", "no such level"))?;
            let si = self.set_of(li);
            let globals =
                set_globals.get(si).ok_or_else(|| Error::internal("global", "no view set"))?;
            for mut hit in top_k(globals, self.loc.level_globals(level), dim, k)? {
                hit.tile = *level
                    .tiles
                    .get(hit.tile)
                    .ok_or_else(|| Error::internal("global", "tile id out of range"))?;
                hit.view = self.flat(si, hit.view);
                hits.push(hit);
            }
        }
        hits.sort_by(|a, b| a.distance.total_cmp(&b.distance).then(a.tile.cmp(&b.tile)));
        hits.truncate(k);
        Ok(hits)
    }

    /// Every view's local features as the rerank reads them.
    fn queries<'v>(&self, views: &'v [ViewSet]) -> Result<Vec<QuerySet<'v>>> {
        let size = self.photo.image.dimensions();
        views
            .iter()
            .map(|set| {
                set.iter()
                    .map(|(view, f)| Ok((view.rotation_deg, LocalFeatures::of_image(f, size)?)))
                    .collect::<Result<Vec<_>>>()
            })
            .collect()
    }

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
    async fn rerank(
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
    /// ([`ScoreCache`]). The pairs not yet scored are computed `threads` at a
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
                    .filter(|&(r, p)| !cache.contains_key(&(it.si, it.tile, it.rank, r, p)))
                    .collect();
                (!views.is_empty()).then_some(ScoreUnit { item: *it, views })
            };
            items.iter().zip(&views).filter_map(missing).collect::<Vec<_>>()
        };
        let scored = self.score_units(clock, queries, &units, offload).await?;
        let mut cache = self.cache()?;
        for (u, candidates) in units.iter().zip(scored) {
            for (&(r, p), c) in u.views.iter().zip(candidates) {
                cache.insert((u.item.si, u.item.tile, u.item.rank, r, p), c);
            }
        }
        let score = self.opts.rerank.score;
        let best = |(it, v): (&ScoreItem, &Vec<(usize, bool)>)| -> Result<Option<BestView>> {
            let set = queries.get(it.si).ok_or_else(|| Error::internal("rerank", "no view set"))?;
            let mut found = Vec::with_capacity(v.len());
            for &(r, p) in v {
                let c = cache
                    .get(&(it.si, it.tile, it.rank, r, p))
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
    async fn constrained(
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
    /// [`super::POOL_RADIUS_M`] of the place's best-ranked supported tile):
    /// a multi-region bundle can put a tile of another region first on a
    /// handful of chance inliers. The place whose pose is trusted with the
    /// most inliers wins; with none trusted, the top-1 place's answer.
    async fn solve_places(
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

    /// Stage 5: the report of the run (its `views` left empty, see
    /// [`ViewsRun::view_reports`]; `notes` are the caller's).
    fn report(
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
    fn view_reports(&self, views: &[ViewSet], sets: &[usize]) -> Vec<ViewReport> {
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

impl Priors {
    /// The priors of `photo` under `opts`; `scaled`: the photo has a scale
    /// prior (the scale range needs one).
    fn of(photo: &Photo, opts: &LocateOptions, scaled: bool) -> Priors {
        let recorded = relative_altitude_m(photo);
        let pose_prior = opts.prior.pose_prior;
        let height_range = recorded.filter(|_| pose_prior).map(plausible_heights_m);
        let heading_axis = yaw_deg(photo)
            .filter(|_| pose_prior && opts.view.rotations == RotationSearch::Auto)
            .map(|y| (y, HEADING_PRIOR_TOLERANCE_DEG));
        let rerank_prior = opts.prior.rerank_prior != RerankPrior::Off;
        // A camera at height h sees the ground at alt/h of the recorded scale.
        let scale_ratios = match (recorded, height_range) {
            (Some(alt), Some([lo, hi])) if rerank_prior && scaled => {
                Some([alt / hi, if lo > 0.0 { alt / lo } else { f64::INFINITY }])
            }
            _ => None,
        };
        let turn_tolerance = heading_axis.filter(|_| rerank_prior).map(|(_, tol)| tol);
        Priors { recorded, height_range, heading_axis, scale_ratios, turn_tolerance }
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

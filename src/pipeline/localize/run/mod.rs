//! One pass of the pipeline over one set of query views, stage by stage:
//! describe the views and retrieve (here) → rerank ([`rerank`]) → one
//! pooled pose per place ([`pose`]) → the report ([`report`]).

use std::collections::HashMap;

use crate::error::{Error, Result, ResultExt};
use crate::features::extractor::{covering_features, view_features, ImageFeatures};
use crate::features::views::{ShrunkPhoto, View};
use crate::imagery::photo::Photo;
use crate::parallel::{is_offloaded, JobKind, Offload};
use crate::pipeline::rerank::{LocalFeatures, RankedCandidate};
use crate::pipeline::retrieval::{top_k, Retrieved};

use super::observer::{Clock, Stage};
use super::offload::{network_context, network_job, read_network_result, QueryView};
use super::options::{LocateOptions, RerankPrior, RotationSearch};
use super::photo::{relative_altitude_m, yaw_deg, PhotoGeometry};
use super::report::{LocateReport, StageTimings};
use super::trust::{plausible_heights_m, HEADING_PRIOR_TOLERANCE_DEG};
use super::Localizer;

mod pose;
mod report;
mod rerank;

/// The views of one view set (one scale), each with its network features;
/// a prefix of the rotation search's rotations.
pub(super) type ViewSet = Vec<(View, ImageFeatures)>;

/// A view set's views as the rerank reads them: `(rotation in degrees, features)`.
type QuerySet<'v> = Vec<QueryView<'v>>;

/// The view that ranked a tile: `(view set, view, global rank)`.
type RankingView = (usize, usize, usize);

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

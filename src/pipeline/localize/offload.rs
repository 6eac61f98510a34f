//! The pipeline's offloaded jobs ([`crate::parallel::Offload`]): their byte
//! encodings and [`OffloadHelper`], the code a helper runs on them.
//!
//! * [`JobKind::NetworkPass`]: context the model's SHA-256 (a helper with
//!   another model refuses the batch); job one normalized input
//!   ([`Extractor::pass`]); result its [`ImageFeatures`].
//! * [`JobKind::TileScore`]: context the rerank settings and every view's
//!   local features; job one tile's features and the views (with their
//!   transform priors) that may match it; result each view's
//!   [`RankedCandidate`] ([`score_views`]).

use crate::error::{Error, Result};
use crate::features::extractor::{Extractor, ImageFeatures};
use crate::features::keypoints::Keypoints;
use crate::features::matching::DescriptorSet;
use crate::geometry::transform2d::{Transform2, TransformModel};
use crate::parallel::{ByteReader, ByteWriter, JobKind, Offload, OffloadFuture};
use crate::pipeline::rerank::{
    score_candidate_with_prior, InlierPair, LocalFeatures, RankedCandidate, RerankParams,
    RerankScore, TransformPrior,
};

/// The best of the views of a view set against one tile: `(candidate,
/// the view's rotation in degrees, the view's index in its set)`.
pub(super) type BestView = (RankedCandidate, f64, usize);

/// One view of a view set as the rerank reads it: `(rotation in degrees, features)`.
pub(super) type QueryView<'v> = (f64, LocalFeatures<'v>);

/// Whether candidate `a` is better than `b` under `score` (F_dist: lower,
/// ties to more inliers; F_num: more inliers).
fn better(a: &RankedCandidate, b: &RankedCandidate, score: RerankScore) -> bool {
    match score {
        RerankScore::FDist => {
            a.score < b.score || (a.score == b.score && a.inliers.len() > b.inliers.len())
        }
        RerankScore::FNum => a.score > b.score,
    }
}

/// `c` with its RANSAC result discarded (too little support).
pub(super) fn unsupported(mut c: RankedCandidate, score: RerankScore) -> RankedCandidate {
    c.inliers.clear();
    c.transform = None;
    c.score = score.no_support();
    c
}

/// The rerank of one tile against some views of a view set: each of
/// `tries` (`(view index in set, prior)`) scored against `tile`
/// ([`score_candidate_with_prior`]), in order, a candidate with fewer than
/// `min_inliers` inliers counted as unsupported. [`best_of`] picks the one
/// that ranks the tile.
///
/// # Errors
/// Those of [`score_candidate_with_prior`]; [`Error::Internal`] for a view
/// index outside `set`.
pub(super) fn score_views(
    set: &[QueryView],
    tile: &LocalFeatures,
    (tile_id, rank): (usize, usize),
    tries: &[(usize, Option<TransformPrior>)],
    params: &RerankParams,
    min_inliers: usize,
) -> Result<Vec<RankedCandidate>> {
    let mut out = Vec::with_capacity(tries.len());
    for (r, prior) in tries {
        let (_, q) = set.get(*r).ok_or_else(|| Error::internal("rerank", "no such view"))?;
        let c = score_candidate_with_prior(q, tile, tile_id, rank, params, prior.as_ref())?;
        out.push(if c.inliers.len() < min_inliers { unsupported(c, params.score) } else { c });
    }
    Ok(out)
}

/// The best of one tile's candidates `(candidate, view rotation in degrees,
/// view index)` under `score`, the earliest on ties; `None` for none.
pub(super) fn best_of(
    candidates: impl IntoIterator<Item = BestView>,
    score: RerankScore,
) -> Option<BestView> {
    let mut best: Option<BestView> = None;
    for b in candidates {
        if best.as_ref().is_none_or(|(c, ..)| better(&b.0, c, score)) {
            best = Some(b);
        }
    }
    best
}

/// Local features that own their data (a decoded view or tile).
#[derive(Clone, Debug)]
struct OwnedFeatures {
    keypoints: Vec<[f64; 2]>,
    descriptors: Vec<f32>,
    dim: usize,
    image_size: (u32, u32),
}

impl OwnedFeatures {
    fn view(&self) -> Result<LocalFeatures<'_>> {
        Ok(LocalFeatures {
            keypoints: &self.keypoints,
            descriptors: DescriptorSet::new(&self.descriptors, self.dim)?,
            image_size: self.image_size,
        })
    }

    fn read(r: &mut ByteReader) -> Result<OwnedFeatures> {
        let image_size = (r.u32()?, r.u32()?);
        let dim = r.usize()?;
        Ok(OwnedFeatures { keypoints: r.points()?, descriptors: r.f32s()?, dim, image_size })
    }
}

fn write_features(w: &mut ByteWriter, f: &LocalFeatures) {
    w.u32(f.image_size.0);
    w.u32(f.image_size.1);
    w.usize(f.descriptors.dim());
    w.points(f.keypoints);
    w.f32s(f.descriptors.as_slice());
}

/// The context of a batch of [`JobKind::TileScore`] jobs: the rerank
/// settings and the view sets' features.
#[derive(Debug)]
struct ScoreContext {
    params: RerankParams,
    min_inliers: usize,
    sets: Vec<Vec<(f64, OwnedFeatures)>>,
}

/// Encodes the context of a batch of [`JobKind::TileScore`] jobs.
///
/// # Errors
/// [`Error::Internal`] when the settings cannot be written.
pub(super) fn score_context(
    params: &RerankParams,
    min_inliers: usize,
    sets: &[Vec<QueryView>],
) -> Result<Vec<u8>> {
    let mut w = ByteWriter::new();
    let json = serde_json::to_vec(params)
        .map_err(|e| Error::internal("offloaded rerank", e.to_string()))?;
    w.bytes(&json);
    w.usize(min_inliers);
    w.len(sets.len());
    for set in sets {
        w.len(set.len());
        for (rotation_deg, f) in set {
            w.f64(*rotation_deg);
            write_features(&mut w, f);
        }
    }
    Ok(w.into_bytes())
}

fn read_score_context(bytes: &[u8]) -> Result<ScoreContext> {
    let mut r = ByteReader::new(bytes);
    let params: RerankParams = serde_json::from_slice(r.bytes()?)
        .map_err(|e| Error::bad_input("offloaded rerank settings", e.to_string()))?;
    let min_inliers = r.usize()?;
    let n = r.len(4)?;
    let mut sets = Vec::with_capacity(n);
    for _ in 0..n {
        let m = r.len(8)?;
        let mut set = Vec::with_capacity(m);
        for _ in 0..m {
            set.push((r.f64()?, OwnedFeatures::read(&mut r)?));
        }
        sets.push(set);
    }
    r.finish()?;
    Ok(ScoreContext { params, min_inliers, sets })
}

fn write_prior(w: &mut ByteWriter, p: &Option<TransformPrior>) {
    let Some(p) = p else {
        w.u8(0);
        return;
    };
    w.u8(1);
    match p.scale {
        Some((e, [lo, hi])) => {
            w.u8(1);
            w.f64(e);
            w.f64(lo);
            w.f64(hi);
        }
        None => w.u8(0),
    }
    match p.rotation_deg {
        Some((e, tol)) => {
            w.u8(1);
            w.f64(e);
            w.f64(tol);
        }
        None => w.u8(0),
    }
}

fn read_prior(r: &mut ByteReader) -> Result<Option<TransformPrior>> {
    if r.u8()? == 0 {
        return Ok(None);
    }
    let scale = if r.u8()? == 1 { Some((r.f64()?, [r.f64()?, r.f64()?])) } else { None };
    let rotation_deg = if r.u8()? == 1 { Some((r.f64()?, r.f64()?)) } else { None };
    Ok(Some(TransformPrior { scale, rotation_deg }))
}

/// Encodes a [`JobKind::TileScore`] job: tile `tile_id` at global rank
/// `rank`, with features `tile`, against the views `tries` of view set `set`.
pub(super) fn score_job(
    set: usize,
    (tile_id, rank): (usize, usize),
    tile: &LocalFeatures,
    tries: &[(usize, Option<TransformPrior>)],
) -> Vec<u8> {
    let mut w = ByteWriter::new();
    w.usize(set);
    w.usize(tile_id);
    w.usize(rank);
    write_features(&mut w, tile);
    w.len(tries.len());
    for (r, prior) in tries {
        w.usize(*r);
        write_prior(&mut w, prior);
    }
    w.into_bytes()
}

fn run_score(ctx: &ScoreContext, job: &[u8]) -> Result<Vec<u8>> {
    let mut r = ByteReader::new(job);
    let (si, tile_id, rank) = (r.usize()?, r.usize()?, r.usize()?);
    let tile = OwnedFeatures::read(&mut r)?;
    let n = r.len(9)?;
    let tries =
        (0..n).map(|_| Ok((r.usize()?, read_prior(&mut r)?))).collect::<Result<Vec<_>>>()?;
    r.finish()?;
    let owned =
        ctx.sets.get(si).ok_or_else(|| Error::bad_input("offloaded rerank", "no such view set"))?;
    let set = owned.iter().map(|(rot, f)| Ok((*rot, f.view()?))).collect::<Result<Vec<_>>>()?;
    let scored =
        score_views(&set, &tile.view()?, (tile_id, rank), &tries, &ctx.params, ctx.min_inliers)?;
    let mut w = ByteWriter::new();
    w.len(scored.len());
    for c in &scored {
        write_candidate(&mut w, c);
    }
    Ok(w.into_bytes())
}

/// Decodes the result of a [`JobKind::TileScore`] job: one candidate per
/// view of the job, in its order.
///
/// # Errors
/// [`Error::BadInput`] for bytes that are not such a result.
pub(super) fn read_score_result(bytes: &[u8]) -> Result<Vec<RankedCandidate>> {
    let mut r = ByteReader::new(bytes);
    let n = r.len(37)?;
    let out = (0..n).map(|_| read_candidate(&mut r)).collect::<Result<Vec<_>>>()?;
    r.finish()?;
    Ok(out)
}

const MODELS: [TransformModel; 4] = [
    TransformModel::Euclidean,
    TransformModel::Similarity,
    TransformModel::Affine,
    TransformModel::Projective,
];

fn write_candidate(w: &mut ByteWriter, c: &RankedCandidate) {
    w.usize(c.tile);
    w.usize(c.global_rank);
    w.usize(c.matches);
    w.f64(c.score);
    w.len(c.inliers.len());
    for p in &c.inliers {
        w.usize(p.query_kp);
        w.usize(p.tile_kp);
        w.points(&[p.query_px, p.tile_px]);
    }
    match &c.transform {
        None => w.u8(0),
        Some(t) => {
            w.u8(1);
            w.u8(MODELS.iter().position(|m| *m == t.model).unwrap_or(2) as u8);
            for v in t.matrix.iter() {
                w.f64(*v);
            }
        }
    }
}

fn read_candidate(r: &mut ByteReader) -> Result<RankedCandidate> {
    let (tile, global_rank, matches, score) = (r.usize()?, r.usize()?, r.usize()?, r.f64()?);
    let n = r.len(52)?;
    let mut inliers = Vec::with_capacity(n);
    for _ in 0..n {
        let (query_kp, tile_kp) = (r.usize()?, r.usize()?);
        let [query_px, tile_px]: [[f64; 2]; 2] = r
            .points()?
            .try_into()
            .map_err(|_| Error::bad_input("offloaded rerank", "an inlier is not two points"))?;
        inliers.push(InlierPair { query_kp, tile_kp, query_px, tile_px });
    }
    let transform = match r.u8()? {
        0 => None,
        _ => {
            let model = *MODELS
                .get(usize::from(r.u8()?))
                .ok_or_else(|| Error::bad_input("offloaded rerank", "unknown transform model"))?;
            let mut m = [0.0f64; 9];
            for v in &mut m {
                *v = r.f64()?;
            }
            Some(Transform2 { model, matrix: nalgebra::Matrix3::from_column_slice(&m) })
        }
    };
    Ok(RankedCandidate { tile, global_rank, matches, score, inliers, transform })
}

/// Encodes the context of a batch of [`JobKind::NetworkPass`] jobs.
pub(super) fn network_context(extractor: &Extractor) -> Vec<u8> {
    let mut w = ByteWriter::new();
    w.bytes(extractor.model().sha256.as_bytes());
    w.into_bytes()
}

/// Encodes a [`JobKind::NetworkPass`] job.
pub(super) fn network_job(input: &[f32]) -> Vec<u8> {
    let mut w = ByteWriter::new();
    w.f32s(input);
    w.into_bytes()
}

fn run_network(extractor: &Extractor, context: &[u8], job: &[u8]) -> Result<Vec<u8>> {
    let mut c = ByteReader::new(context);
    if c.bytes()? != extractor.model().sha256.as_bytes() {
        return Err(Error::bad_input("offloaded network pass", "the helper has another model"));
    }
    let mut r = ByteReader::new(job);
    let input = r.f32s()?;
    r.finish()?;
    let f = extractor.pass(&input)?;
    let mut w = ByteWriter::new();
    w.f32s(&f.global);
    w.usize(f.keypoints.dim);
    w.points(&f.keypoints.positions);
    w.f32s(&f.keypoints.scores);
    w.f32s(&f.keypoints.descriptors);
    Ok(w.into_bytes())
}

/// Decodes the result of a [`JobKind::NetworkPass`] job.
///
/// # Errors
/// [`Error::BadInput`] for bytes that are not such a result.
pub(super) fn read_network_result(bytes: &[u8]) -> Result<ImageFeatures> {
    let mut r = ByteReader::new(bytes);
    let global = r.f32s()?;
    let dim = r.usize()?;
    let keypoints =
        Keypoints { positions: r.points()?, scores: r.f32s()?, descriptors: r.f32s()?, dim };
    r.finish()?;
    Ok(ImageFeatures { global, keypoints })
}

/// What a helper runs: the network, and the decoded context of the batch
/// it is working on.
#[derive(Debug)]
pub struct OffloadHelper {
    extractor: Extractor,
    context: Option<(u64, ScoreContext)>,
}

impl OffloadHelper {
    /// A helper with its own copy of the network (the caller's model).
    pub fn new(extractor: Extractor) -> OffloadHelper {
        OffloadHelper { extractor, context: None }
    }

    /// Runs one job of `kind` of batch `batch` (the context is decoded once
    /// per batch) and returns its encoded result.
    ///
    /// # Errors
    /// [`Error::BadInput`] for bytes that are not such a job or context, or
    /// a network pass for another model; the job's own errors.
    pub fn run(
        &mut self,
        kind: JobKind,
        batch: u64,
        context: &[u8],
        job: &[u8],
    ) -> Result<Vec<u8>> {
        match kind {
            JobKind::NetworkPass => run_network(&self.extractor, context, job),
            JobKind::TileScore => {
                if self.context.as_ref().is_none_or(|(b, _)| *b != batch) {
                    self.context = Some((batch, read_score_context(context)?));
                }
                match &self.context {
                    Some((_, ctx)) => run_score(ctx, job),
                    None => Err(Error::internal("offloaded rerank", "no context")),
                }
            }
        }
    }
}

/// An [`Offload`] that runs every batch at once on the caller's thread,
/// through the encodings and an [`OffloadHelper`]: what the page's helpers
/// compute, natively, for tests.
#[derive(Debug)]
pub struct LoopbackOffload {
    helper: std::cell::RefCell<OffloadHelper>,
    helpers: usize,
    batches: std::cell::Cell<u64>,
}

impl LoopbackOffload {
    /// Pretends to be `helpers` helpers, with the network `extractor`.
    pub fn new(extractor: Extractor, helpers: usize) -> LoopbackOffload {
        LoopbackOffload {
            helper: std::cell::RefCell::new(OffloadHelper::new(extractor)),
            helpers,
            batches: std::cell::Cell::new(0),
        }
    }

    /// Batches submitted so far.
    pub fn batches(&self) -> u64 {
        self.batches.get()
    }
}

impl Offload for LoopbackOffload {
    fn helpers(&self) -> usize {
        self.helpers
    }

    fn submit(&self, kind: JobKind, context: Vec<u8>, jobs: Vec<Vec<u8>>) -> OffloadFuture<'_> {
        let batch = self.batches.get() + 1;
        self.batches.set(batch);
        let out = jobs
            .iter()
            .map(|j| self.helper.borrow_mut().run(kind, batch, &context, j))
            .collect::<Result<Vec<_>>>();
        Box::pin(std::future::ready(out))
    }
}

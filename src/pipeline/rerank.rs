//! F_dist / F_num reranking of the global candidates (spec §5.4, §9 rows 14–16).
//!
//! For each candidate tile: exact nearest neighbours of the descriptors
//! ([`crate::features::matching`]), the adaptive distance filter ([`crate::features::adf`]), then
//! RANSAC ([`crate::geometry::ransac`]) on the surviving keypoint pairs, and a score:
//!
//! * **F_dist** (the paper's): the mean displacement `‖q_k − r_k‖` of the inlier
//!   pairs as if the two images were overlaid, in pixels of the S×S frame
//!   ([`FDIST_FRAME_PX`]); no transform is applied. Lower is better.
//! * **F_num** (default): the inlier count. Higher is better.
//!
//! **Why F_num is the default.** F_dist rewards a tile whose inliers sit at
//! the same pixels as the photo's — a prior for "same centre, same
//! orientation" (spec §8 item 9) that holds in the paper's benchmark, where a
//! tile is cut around each photo, but not for a region cut into overlapping
//! tiles (the photo lies anywhere in a tile) nor for an oblique frame, whose
//! nadir is far from its image centre. It then ranks a tile with 8 chance
//! inliers at a small displacement above the right tile with 24: measured on
//! the OrthoLoC frame, F_dist puts three tiles of other regions in the
//! top-5 and the frame is not localized; F_num puts five of its own tiles
//! there and the pose is 2–6 m from the truth. The inlier count is also
//! the usual verification score of visual localization pipelines.
//!
//! **The S-frame.** The reference code resizes both images to S×S
//! (S = 500) before matching, so its 20 px RANSAC threshold and F_dist are in
//! S-pixels. skyloc keeps keypoints in each image's own pixels and maps both
//! sets to the S-frame with the resize that takes the image's pixel grid onto
//! S×S pixels: `x_S = (x + 0.5)·S/W − 0.5`, `y_S = (y + 0.5)·S/H − 0.5`
//! (crate pixel convention, pixel centres at integers). RANSAC runs in that
//! frame; the transform reported is converted back to own pixels.
//!
//! **Seeds.** Candidate `k` (its global rank) runs RANSAC with seed
//! [`candidate_seed`]`(params.ransac.seed, k)`, so its result depends only on
//! the query, that tile and its rank — not on the other candidates.

use std::fmt;
use std::str::FromStr;

use nalgebra::Matrix3;

use crate::error::{Error, Result, ResultExt};
use crate::features::adf::{adaptive_distance_filter, AdfMode};
use crate::features::extractor::ImageFeatures;
use crate::features::matching::{nearest_neighbours, DescriptorSet};
use crate::geometry::ransac::{ransac_with, RansacParams};
use crate::geometry::transform2d::{linear_part, Transform2, TransformModel};
use crate::rng::SplitMix64;

/// Side S of the square frame both images are mapped to before RANSAC and
/// F_dist, in pixels (spec §5, `--img_size 500`, the paper's size).
pub const FDIST_FRAME_PX: f64 = 500.0;

/// Number of reranked candidates whose inliers feed the pose solve (spec §5.4, §9 row 16).
pub const DEFAULT_TOP_N: usize = 5;

/// How candidates are scored and ordered.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum RerankScore {
    /// Mean inlier displacement in S-frame pixels, ascending (spec §5.4).
    FDist,
    /// Inlier count, descending (the paper's ablation; the default, see the
    /// module docs).
    #[default]
    FNum,
}

impl RerankScore {
    /// The name used by serde, [`FromStr`] and [`fmt::Display`] (`f_dist`, `f_num`).
    pub fn name(self) -> &'static str {
        match self {
            RerankScore::FDist => "f_dist",
            RerankScore::FNum => "f_num",
        }
    }

    /// The score of a candidate without RANSAC support: F_dist `+∞`, F_num 0.
    pub fn no_support(self) -> f64 {
        match self {
            RerankScore::FDist => f64::INFINITY,
            RerankScore::FNum => 0.0,
        }
    }

    /// Orders two scores best first: F_dist ascending, F_num descending.
    pub fn best_first(self, a: f64, b: f64) -> std::cmp::Ordering {
        match self {
            RerankScore::FDist => a.total_cmp(&b),
            RerankScore::FNum => b.total_cmp(&a),
        }
    }
}

impl fmt::Display for RerankScore {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for RerankScore {
    type Err = Error;

    /// Parses `f_dist` / `fdist` or `f_num` / `fnum` (ASCII case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "f_dist" | "fdist" => Ok(RerankScore::FDist),
            "f_num" | "fnum" => Ok(RerankScore::FNum),
            _ => {
                Err(Error::bad_input("rerank score", format!("{s:?} is not one of f_dist, f_num")))
            }
        }
    }
}

/// Local features of one image, borrowed: the one view of keypoints and
/// descriptors that matching and the rerank read (a photo view's
/// [`ImageFeatures`], a bundle tile's features).
#[derive(Clone, Copy, Debug)]
pub struct LocalFeatures<'a> {
    /// Keypoints `(x, y)` in the image's own pixels (crate pixel convention).
    pub keypoints: &'a [[f64; 2]],
    /// One descriptor row per keypoint, L2-normalized.
    pub descriptors: DescriptorSet<'a>,
    /// `(width, height)` of the image in pixels.
    pub image_size: (u32, u32),
}

impl<'a> LocalFeatures<'a> {
    /// The keypoints of `features`, detected in an image of `image_size`
    /// `(width, height)` pixels.
    ///
    /// # Errors
    /// [`Error::BadInput`] when the descriptors are not whole rows of the
    /// keypoints' dimension ([`DescriptorSet::new`]).
    pub fn of_image(features: &'a ImageFeatures, image_size: (u32, u32)) -> Result<Self> {
        let k = &features.keypoints;
        Ok(LocalFeatures {
            keypoints: &k.positions,
            descriptors: DescriptorSet::new(&k.descriptors, k.dim)?,
            image_size,
        })
    }

    /// Checks that there is one descriptor per keypoint, the keypoints are
    /// finite and the image size is positive ([`Error::BadInput`] otherwise).
    pub fn validate(&self) -> Result<()> {
        if self.keypoints.len() != self.descriptors.len() {
            return Err(Error::bad_input(
                "features",
                format!(
                    "{} keypoints but {} descriptors",
                    self.keypoints.len(),
                    self.descriptors.len()
                ),
            ));
        }
        if self.image_size.0 == 0 || self.image_size.1 == 0 {
            return Err(Error::bad_input(
                "features",
                format!("image size {}×{} is empty", self.image_size.0, self.image_size.1),
            ));
        }
        if !self.keypoints.iter().all(|p| p[0].is_finite() && p[1].is_finite()) {
            return Err(Error::bad_input("features", "a keypoint coordinate is not finite"));
        }
        Ok(())
    }
}

/// The matrix taking own pixels of an image of `(width, height)` to the
/// S-frame: `x_S = (x + 0.5)·S/W − 0.5` (see the module docs).
pub fn frame_matrix(image_size: (u32, u32)) -> Matrix3<f64> {
    let kx = FDIST_FRAME_PX / f64::from(image_size.0.max(1));
    let ky = FDIST_FRAME_PX / f64::from(image_size.1.max(1));
    Matrix3::new(kx, 0.0, 0.5 * kx - 0.5, 0.0, ky, 0.5 * ky - 0.5, 0.0, 0.0, 1.0)
}

/// Own pixel `p` of an image of `image_size` in the S-frame.
pub fn to_frame(image_size: (u32, u32), p: [f64; 2]) -> [f64; 2] {
    let m = frame_matrix(image_size);
    [m[(0, 0)] * p[0] + m[(0, 2)], m[(1, 1)] * p[1] + m[(1, 2)]]
}

/// Reranking settings.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RerankParams {
    /// Adaptive distance filter mode (default: legacy).
    pub adf: AdfMode,
    /// RANSAC settings, threshold in S-frame pixels; `seed` is mixed with
    /// each candidate's global rank ([`candidate_seed`]).
    pub ransac: RansacParams,
    /// Score used to order candidates (default: F_num).
    pub score: RerankScore,
}

/// One RANSAC inlier correspondence.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct InlierPair {
    /// Index of the query keypoint.
    pub query_kp: usize,
    /// Index of the tile keypoint.
    pub tile_kp: usize,
    /// The query keypoint in the query's own pixels.
    pub query_px: [f64; 2],
    /// The tile keypoint in the tile's own pixels.
    pub tile_px: [f64; 2],
}

/// A scored candidate.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RankedCandidate {
    /// The caller's tile id.
    pub tile: usize,
    /// Position in the global (retrieval) ranking, 0 = best.
    pub global_rank: usize,
    /// Number of matches that passed the ADF.
    pub matches: usize,
    /// F_dist in S-frame pixels (`+∞` when RANSAC found nothing) or F_num
    /// (inlier count, 0 when RANSAC found nothing), per [`RerankParams::score`].
    pub score: f64,
    /// The RANSAC inliers, in ascending query keypoint order; empty when none.
    pub inliers: Vec<InlierPair>,
    /// The RANSAC transform from query own pixels to tile own pixels.
    pub transform: Option<Transform2>,
}

/// What the photo's priors say about the transform from a query view's
/// photo pixels to a tile's own pixels, for [`score_candidate_with_prior`].
/// Each part is optional; a transform must satisfy every part present. Only
/// the top-left 2×2 of the matrix is read: for a projective model that is its
/// linear part at the query's origin, an approximation.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct TransformPrior {
    /// `(expected, [lo, hi])`: tile pixels per photo pixel the scale prior
    /// expects, and the range of ratios of each singular value of the
    /// transform's linear part to it (so an affine may not shear or stretch
    /// beyond what the scale's uncertainty allows either).
    pub scale: Option<(f64, [f64; 2])>,
    /// `(expected, tolerance)`, degrees: the rotation the view's turn
    /// implies (the turn itself: a north-up tile and a view turned by the
    /// recorded yaw) and how far the transform's nearest rotation may be
    /// from it.
    pub rotation_deg: Option<(f64, f64)>,
}

impl TransformPrior {
    /// Whether the linear part of `own` (query photo px → tile px) fits the
    /// prior; a mirror never does.
    pub fn admits(&self, own: &Matrix3<f64>) -> bool {
        let l = linear_part(own);
        if !l.preserves_orientation {
            return false;
        }
        let scale_ok = self
            .scale
            .is_none_or(|(e, [lo, hi])| e > 0.0 && l.scales[0] / e >= lo && l.scales[1] / e <= hi);
        let turn_ok = self.rotation_deg.is_none_or(|(e, tol)| {
            let d = (l.rotation_deg - e).rem_euclid(360.0);
            d.min(360.0 - d) <= tol
        });
        scale_ok && turn_ok
    }
}

/// The RANSAC seed of the candidate at `global_rank`: one SplitMix64 output
/// of a state mixing `seed` and `global_rank`.
pub fn candidate_seed(seed: u64, global_rank: usize) -> u64 {
    SplitMix64::new(seed ^ (global_rank as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)).next_u64()
}

/// The family of `D_t⁻¹ · T · D_q` for a transform `T` of `model` in the
/// S-frame, where `D` are the diagonal frame maps (scales `q`, `t`).
fn own_pixel_model(model: TransformModel, q: (f64, f64), t: (f64, f64)) -> TransformModel {
    let iso_q = q.0 == q.1;
    let iso_t = t.0 == t.1;
    match model {
        TransformModel::Euclidean if iso_q && iso_t && q.0 == t.0 => TransformModel::Euclidean,
        TransformModel::Euclidean | TransformModel::Similarity if iso_q && iso_t => {
            TransformModel::Similarity
        }
        TransformModel::Projective => TransformModel::Projective,
        _ => TransformModel::Affine,
    }
}

fn empty_candidate(
    tile: usize,
    global_rank: usize,
    matches: usize,
    score: RerankScore,
) -> RankedCandidate {
    RankedCandidate {
        tile,
        global_rank,
        matches,
        score: score.no_support(),
        inliers: Vec::new(),
        transform: None,
    }
}

/// Matches, filters, fits and scores one candidate tile against the query
/// (see the module docs). Too few matches or no RANSAC support give an
/// empty candidate (F_dist `+∞` / F_num 0, no inliers, no transform), not an error.
///
/// Errors ([`Error::BadInput`]): invalid features (see [`LocalFeatures::validate`]),
/// descriptor dimensions that differ, or invalid RANSAC parameters.
pub fn score_candidate(
    query: &LocalFeatures,
    tile: &LocalFeatures,
    tile_id: usize,
    global_rank: usize,
    params: &RerankParams,
) -> Result<RankedCandidate> {
    score_candidate_with_prior(query, tile, tile_id, global_rank, params, None)
}

/// [`score_candidate`] whose RANSAC only admits transforms that fit `prior`
/// ([`crate::geometry::ransac::ransac_with`]; the prior is in own pixels, the check
/// converts each S-frame hypothesis back to them). With the photo's
/// recorded scale and yaw this is the rerank's share of the pose prior: the
/// transform from a view brought to the tiles' scale and turned north-up is
/// near a translation, and a consensus that needs a large turn, scale or
/// shear is chance matches or repeated structure. Measured on the Brighton
/// photo DJI_0019: the free RANSAC of the neighbour tile of its right pose
/// settles on a 24-inlier affine turned 24° from the view, so that tile does
/// not confirm the pose; the localizer uses this function for the
/// confirmation only ([`crate::pipeline::localize::RerankPrior`] says why).
pub fn score_candidate_with_prior(
    query: &LocalFeatures,
    tile: &LocalFeatures,
    tile_id: usize,
    global_rank: usize,
    params: &RerankParams,
    prior: Option<&TransformPrior>,
) -> Result<RankedCandidate> {
    query.validate().context("query")?;
    tile.validate().with_context(|| format!("tile {tile_id}"))?;
    let nn = nearest_neighbours(&query.descriptors, &tile.descriptors)
        .with_context(|| format!("tile {tile_id}"))?;
    let kept = adaptive_distance_filter(&nn, params.adf);

    let (mut src, mut dst, mut kps) = (Vec::new(), Vec::new(), Vec::new());
    for m in &kept {
        if let (Some(&q), Some(&r)) =
            (query.keypoints.get(m.query), tile.keypoints.get(m.reference))
        {
            src.push(to_frame(query.image_size, q));
            dst.push(to_frame(tile.image_size, r));
            kps.push((m.query, m.reference, q, r));
        }
    }
    let ransac_params = RansacParams {
        seed: candidate_seed(params.ransac.seed, global_rank),
        ..params.ransac.clone()
    };
    let dq = frame_matrix(query.image_size);
    let dt = frame_matrix(tile.image_size);
    let dt_inv = dt.try_inverse();
    let admit = |t: &Transform2| match (prior, dt_inv) {
        (None, _) => true,
        (Some(p), Some(inv)) => p.admits(&(inv * t.matrix * dq)),
        (Some(_), None) => false,
    };
    let Some(fit) = ransac_with(&src, &dst, &ransac_params, &admit)
        .with_context(|| format!("tile {tile_id}"))?
    else {
        return Ok(empty_candidate(tile_id, global_rank, kept.len(), params.score));
    };

    let mut inliers = Vec::with_capacity(fit.inliers.len());
    let mut sum = 0.0f64;
    for &i in &fit.inliers {
        if let (Some(s), Some(d), Some(&(qk, tk, qp, tp))) = (src.get(i), dst.get(i), kps.get(i)) {
            sum += ((s[0] - d[0]) * (s[0] - d[0]) + (s[1] - d[1]) * (s[1] - d[1])).sqrt();
            inliers.push(InlierPair { query_kp: qk, tile_kp: tk, query_px: qp, tile_px: tp });
        }
    }
    if inliers.is_empty() {
        return Ok(empty_candidate(tile_id, global_rank, kept.len(), params.score));
    }
    let score = match params.score {
        RerankScore::FDist => sum / inliers.len() as f64,
        RerankScore::FNum => inliers.len() as f64,
    };

    let transform = dt_inv.map(|dt_inv| Transform2 {
        model: own_pixel_model(
            fit.transform.model,
            (dq[(0, 0)], dq[(1, 1)]),
            (dt[(0, 0)], dt[(1, 1)]),
        ),
        matrix: dt_inv * fit.transform.matrix * dq,
    });
    Ok(RankedCandidate {
        tile: tile_id,
        global_rank,
        matches: kept.len(),
        score,
        inliers,
        transform,
    })
}

/// Scores every candidate (given in global-rank order: `candidates[k]` has
/// global rank `k` and the caller's tile id `candidates[k].0`) and returns
/// them all, reordered by score with a stable sort, so ties keep the global
/// order: F_dist ascending with `+∞` (no RANSAC support) last, or F_num
/// descending. The first [`DEFAULT_TOP_N`] feed the pose solve.
///
/// Errors: those of [`score_candidate`], naming the tile.
pub fn rerank(
    query: &LocalFeatures,
    candidates: &[(usize, LocalFeatures)],
    params: &RerankParams,
) -> Result<Vec<RankedCandidate>> {
    let mut out = Vec::with_capacity(candidates.len());
    for (rank, (id, tile)) in candidates.iter().enumerate() {
        out.push(score_candidate(query, tile, *id, rank, params)?);
    }
    out.sort_by(|a, b| params.score.best_first(a.score, b.score));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` random unit descriptors of dimension 16.
    fn descriptors(seed: u64, n: usize) -> Vec<f32> {
        let mut r = SplitMix64::new(seed);
        let mut v: Vec<f32> = (0..n * 16).map(|_| (r.next_f64() * 2.0 - 1.0) as f32).collect();
        for row in v.chunks_exact_mut(16) {
            let norm = row.iter().map(|x| x * x).sum::<f32>().sqrt();
            row.iter_mut().for_each(|x| *x /= norm);
        }
        v
    }

    fn keypoints(seed: u64, n: usize, w: f64, h: f64) -> Vec<[f64; 2]> {
        let mut r = SplitMix64::new(seed);
        (0..n).map(|_| [r.next_f64() * w, r.next_f64() * h]).collect()
    }

    struct Tile {
        kps: Vec<[f64; 2]>,
        desc: Vec<f32>,
        size: (u32, u32),
    }

    impl Tile {
        fn features(&self) -> LocalFeatures<'_> {
            LocalFeatures {
                keypoints: &self.kps,
                descriptors: DescriptorSet::new(&self.desc, 16).unwrap(),
                image_size: self.size,
            }
        }
    }

    /// A tile sharing the query's descriptors, its keypoints shifted by
    /// `shift` S-frame pixels (query 1000×1000 own px, tile 250×250).
    fn shifted_tile(query: &Tile, shift: f64) -> Tile {
        let kps = query
            .kps
            .iter()
            .map(|p| {
                let s = to_frame(query.size, *p);
                // S-frame → tile own pixels (250 px: factor 2).
                [(s[0] + shift + 0.5) / 2.0 - 0.5, (s[1] + 0.5) / 2.0 - 0.5]
            })
            .collect();
        Tile { kps, desc: query.desc.clone(), size: (250, 250) }
    }

    fn query() -> Tile {
        Tile { kps: keypoints(1, 60, 1000.0, 1000.0), desc: descriptors(2, 60), size: (1000, 1000) }
    }

    #[test]
    fn frame_mapping_follows_the_pixel_convention() {
        assert_eq!(to_frame((1000, 500), [-0.5, -0.5]), [-0.5, -0.5]);
        assert_eq!(to_frame((1000, 500), [999.5, 499.5]), [499.5, 499.5]);
        assert_eq!(to_frame((500, 500), [12.25, 3.0]), [12.25, 3.0]);
    }

    #[test]
    fn f_dist_is_the_mean_overlay_displacement_in_the_frame() {
        let q = query();
        let t = shifted_tile(&q, 12.0);
        let p = RerankParams { score: RerankScore::FDist, ..Default::default() };
        let c = score_candidate(&q.features(), &t.features(), 7, 3, &p).unwrap();
        assert_eq!((c.tile, c.global_rank), (7, 3));
        assert!(c.matches >= 20, "{}", c.matches);
        assert_eq!(c.inliers.len(), c.matches);
        assert!((c.score - 12.0).abs() < 1e-9, "{}", c.score);
        let t2 = c.transform.unwrap();
        for p in &c.inliers {
            let m = t2.apply(p.query_px).unwrap();
            assert!((m[0] - p.tile_px[0]).abs() < 1e-6 && (m[1] - p.tile_px[1]).abs() < 1e-6);
            assert_eq!(q.kps[p.query_kp], p.query_px);
            assert_eq!(t.kps[p.tile_kp], p.tile_px);
        }
        assert_eq!(t2.model, TransformModel::Affine);
    }

    #[test]
    fn unrelated_and_tiny_candidates_score_infinity() {
        let q = query();
        // Unrelated descriptors on one spot: every RANSAC sample is degenerate.
        let junk =
            Tile { kps: vec![[100.0, 100.0]; 60], desc: descriptors(6, 60), size: (250, 250) };
        let tiny =
            Tile { kps: q.kps[..2].to_vec(), desc: q.desc[..32].to_vec(), size: (1000, 1000) };
        let empty = Tile { kps: vec![], desc: vec![], size: (100, 100) };
        for t in [&junk, &tiny, &empty] {
            let p = RerankParams { score: RerankScore::FDist, ..Default::default() };
            let c = score_candidate(&q.features(), &t.features(), 0, 0, &p).unwrap();
            assert_eq!(c.score, f64::INFINITY);
            assert!(c.inliers.is_empty() && c.transform.is_none());
            let p = RerankParams { score: RerankScore::FNum, ..Default::default() };
            let c = score_candidate(&q.features(), &t.features(), 0, 0, &p).unwrap();
            assert_eq!(c.score, 0.0);
        }
    }

    #[test]
    fn rerank_orders_by_score_stably_and_keeps_all() {
        let q = query();
        let near = shifted_tile(&q, 3.0);
        let far = shifted_tile(&q, 40.0);
        let far2 = shifted_tile(&q, 40.0);
        let junk = Tile {
            kps: keypoints(5, 60, 250.0, 250.0),
            desc: descriptors(6, 60),
            size: (250, 250),
        };
        let cands = vec![
            (10, junk.features()),
            (11, far.features()),
            (12, near.features()),
            (13, far2.features()),
        ];
        let p = RerankParams { score: RerankScore::FDist, ..Default::default() };
        let r = rerank(&q.features(), &cands, &p).unwrap();
        assert_eq!(r.iter().map(|c| c.tile).collect::<Vec<_>>(), vec![12, 11, 13, 10]);
        assert_eq!(r.iter().map(|c| c.global_rank).collect::<Vec<_>>(), vec![2, 1, 3, 0]);
        let p = RerankParams { score: RerankScore::FNum, ..Default::default() };
        let r = rerank(&q.features(), &cands, &p).unwrap();
        // Equal inlier counts keep the global order; the junk tile is last.
        assert_eq!(r.iter().map(|c| c.tile).collect::<Vec<_>>(), vec![11, 12, 13, 10]);
    }

    #[test]
    fn a_candidate_does_not_depend_on_the_others() {
        let q = query();
        let t = shifted_tile(&q, 5.0);
        let alone = rerank(&q.features(), &[(1, t.features())], &RerankParams::default()).unwrap();
        let direct =
            score_candidate(&q.features(), &t.features(), 1, 0, &RerankParams::default()).unwrap();
        assert_eq!(alone[0], direct);
        assert_ne!(candidate_seed(0, 0), candidate_seed(0, 1));
        assert_ne!(candidate_seed(0, 1), candidate_seed(1, 0));
    }

    #[test]
    fn invalid_features_are_errors() {
        let q = query();
        let mut bad = shifted_tile(&q, 1.0);
        bad.kps.pop();
        assert!(score_candidate(&q.features(), &bad.features(), 4, 0, &RerankParams::default())
            .is_err());
        let zero = Tile { kps: vec![], desc: vec![], size: (0, 10) };
        assert!(score_candidate(&q.features(), &zero.features(), 4, 0, &RerankParams::default())
            .is_err());
        let other_dim = vec![0.5f32; 8];
        let kps = [[0.0, 0.0]];
        let f = LocalFeatures {
            keypoints: &kps,
            descriptors: DescriptorSet::new(&other_dim, 8).unwrap(),
            image_size: (9, 9),
        };
        assert!(score_candidate(&q.features(), &f, 4, 0, &RerankParams::default()).is_err());
    }

    #[test]
    fn a_transform_prior_admits_only_the_expected_scale_turn_and_handedness() {
        let sim = |k: f64, deg: f64| {
            let (c, s) = (deg.to_radians().cos(), deg.to_radians().sin());
            Matrix3::new(k * c, -k * s, 40.0, k * s, k * c, -9.0, 0.0, 0.0, 1.0)
        };
        let p =
            TransformPrior { scale: Some((0.04, [0.75, 1.5])), rotation_deg: Some((170.0, 15.0)) };
        assert!(p.admits(&sim(0.04, 170.0)));
        assert!(p.admits(&sim(0.031, -176.0)), "the turn wraps around ±180°");
        assert!(p.admits(&sim(0.059, 156.0)));
        assert!(!p.admits(&sim(0.029, 170.0)), "too small");
        assert!(!p.admits(&sim(0.061, 170.0)), "too large");
        assert!(!p.admits(&sim(0.04, 150.0)), "turned too far");
        let mut mirrored = sim(0.04, 170.0);
        mirrored[(0, 1)] = -mirrored[(0, 1)];
        mirrored[(1, 1)] = -mirrored[(1, 1)];
        assert!(!p.admits(&mirrored));
        // A shear whose area scale is right but that stretches one direction 2×.
        let sheared = sim(0.04, 170.0) * Matrix3::new(2.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0);
        assert!(!p.admits(&sheared));
        let turn_only = TransformPrior { scale: None, ..p };
        assert!(turn_only.admits(&sim(7.0, 165.0)) && !turn_only.admits(&sim(1.0, 0.0)));
        assert!(TransformPrior::default().admits(&sim(123.0, 45.0)));
    }

    #[test]
    fn the_prior_is_checked_in_own_pixels_and_refuses_a_consensus_outside_it() {
        // Query 1000×600 own px, tile 250×250: the true own-pixel map is a 30° turn at
        // scale 0.2 — anisotropic in the S-frame, a similarity in own pixels.
        let q = Tile {
            kps: keypoints(3, 80, 1000.0, 600.0),
            desc: descriptors(4, 80),
            size: (1000, 600),
        };
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let own = Matrix3::new(0.2 * c, -0.2 * s, 40.0, 0.2 * s, 0.2 * c, 20.0, 0.0, 0.0, 1.0);
        let kps =
            q.kps.iter().map(|p| crate::geometry::transform2d::apply_matrix(&own, *p).unwrap());
        let t = Tile { kps: kps.collect(), desc: q.desc.clone(), size: (250, 250) };
        let params = RerankParams { score: RerankScore::FNum, ..Default::default() };
        let free = score_candidate(&q.features(), &t.features(), 0, 0, &params).unwrap();
        assert_eq!(free.inliers.len(), 80);
        let right =
            TransformPrior { scale: Some((0.2, [0.9, 1.1])), rotation_deg: Some((30.0, 5.0)) };
        let c =
            score_candidate_with_prior(&q.features(), &t.features(), 0, 0, &params, Some(&right))
                .unwrap();
        assert_eq!(c, free);
        for wrong in [
            TransformPrior { rotation_deg: Some((0.0, 15.0)), ..right },
            TransformPrior { scale: Some((0.4, [0.75, 1.5])), ..right },
        ] {
            let c = score_candidate_with_prior(
                &q.features(),
                &t.features(),
                0,
                0,
                &params,
                Some(&wrong),
            )
            .unwrap();
            assert!(c.inliers.is_empty() && c.transform.is_none(), "{wrong:?}");
        }
    }

    #[test]
    fn own_pixel_model_classes() {
        use TransformModel::*;
        assert_eq!(own_pixel_model(Euclidean, (2.0, 2.0), (2.0, 2.0)), Euclidean);
        assert_eq!(own_pixel_model(Euclidean, (2.0, 2.0), (1.0, 1.0)), Similarity);
        assert_eq!(own_pixel_model(Similarity, (2.0, 1.0), (1.0, 1.0)), Affine);
        assert_eq!(own_pixel_model(Projective, (2.0, 1.0), (1.0, 1.0)), Projective);
        assert_eq!("fnum".parse::<RerankScore>().unwrap(), RerankScore::FNum);
        assert_eq!(serde_json::to_string(&RerankScore::FDist).unwrap(), "\"f_dist\"");
    }
}

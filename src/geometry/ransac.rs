//! Seeded RANSAC over the 2-D transform models (spec §5.3, §9 row 14).
//!
//! Follows scikit-image 0.19.3 `measure.ransac` as used by the reference code,
//! with three documented departures:
//!
//! * the RNG is [`SplitMix64`](crate::rng::SplitMix64) with a caller-given seed (the reference is unseeded);
//! * trials stop early once `N = log(1 − p) / log(1 − wˢ)` trials have run
//!   (`p` = [`RansacParams::confidence`], `w` = best inlier ratio so far,
//!   `s` = minimal sample size); the reference's stop probability is 1, so it
//!   always runs all trials — pass `confidence = 1.0` to reproduce that;
//! * after the loop the model is refitted on its inliers by least squares
//!   and the inlier set is recomputed from the refit, repeated while the
//!   inlier count grows (LO-RANSAC style). The reference returns the
//!   best hypothesis' inlier mask with the refitted model.
//!
//! A pair `i` is an inlier of transform `T` iff `‖T(src_i) − dst_i‖ < threshold`
//! (strict, as skimage). The best hypothesis has the most inliers; ties go to
//! the lower truncated cost `Σ_i min(r_i², threshold²)` over all pairs.
//! Samples whose fit is degenerate are redrawn and do not count as trials;
//! at most [`MAX_ATTEMPTS_PER_TRIAL`]` · max_trials` samples are drawn in all.

use crate::error::{Error, Result};
use crate::geometry::consensus::{
    consensus, Estimator, RandomSampler, Support, TrialBudget, MAX_SAMPLE_SIZE,
};
pub use crate::geometry::consensus::{required_trials, TrialFormula};
use crate::geometry::transform2d::{fit, Transform2, TransformModel};
#[cfg(test)]
use crate::rng::SplitMix64;

/// Default inlier threshold: 20 px in the S = 500 px frame of both images (spec §5.3).
pub const DEFAULT_THRESHOLD_PX: f64 = 20.0;

/// Default upper bound on counted (non-degenerate) trials (spec §5.3: skimage `max_trials = 5000`).
pub const DEFAULT_MAX_TRIALS: u32 = 5000;

/// Default probability `p` that at least one sample is outlier-free when the
/// loop stops early (dimensionless; skyloc's choice, the reference uses 1).
pub const DEFAULT_CONFIDENCE: f64 = 0.999;

/// Largest accepted [`RansacParams::max_trials`]: 200 times the default
/// 5000. Every trial scores all pairs, so 2³² − 1 trials would not finish.
pub const MAX_TRIALS_LIMIT: u32 = 1_000_000;

/// At most this many samples are drawn per allowed trial, bounding the work
/// spent on degenerate samples (dimensionless).
pub const MAX_ATTEMPTS_PER_TRIAL: u32 = 10;

/// Maximum number of least-squares refits after the sampling loop.
pub const MAX_REFITS: usize = 5;

/// RANSAC settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RansacParams {
    /// The transform family fitted (default affine, spec §5.3).
    pub model: TransformModel,
    /// Inlier threshold in destination pixels, strict (`residual < threshold`).
    pub threshold_px: f64,
    /// Maximum number of counted trials (1 ..= [`MAX_TRIALS_LIMIT`]).
    pub max_trials: u32,
    /// Early-stop confidence `p` in `[0, 1]`; 1 runs all `max_trials`.
    pub confidence: f64,
    /// Seed of the [`SplitMix64`](crate::rng::SplitMix64) sample stream.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            model: TransformModel::Affine,
            threshold_px: DEFAULT_THRESHOLD_PX,
            max_trials: DEFAULT_MAX_TRIALS,
            confidence: DEFAULT_CONFIDENCE,
            seed: 0,
        }
    }
}

impl RansacParams {
    /// Checks the ranges documented on each field ([`Error::BadInput`] otherwise).
    pub fn validate(&self) -> Result<()> {
        if !(self.threshold_px.is_finite() && self.threshold_px > 0.0) {
            return Err(Error::bad_input(
                "RANSAC threshold",
                format!("{} px is not a positive finite number", self.threshold_px),
            ));
        }
        if self.max_trials == 0 {
            return Err(Error::bad_input("RANSAC max_trials", "must be at least 1"));
        }
        if self.max_trials > MAX_TRIALS_LIMIT {
            return Err(Error::bad_input(
                "RANSAC max_trials",
                format!(
                    "{} is more than the largest accepted, {MAX_TRIALS_LIMIT}",
                    self.max_trials
                ),
            ));
        }
        if !(0.0..=1.0).contains(&self.confidence) {
            return Err(Error::bad_input(
                "RANSAC confidence",
                format!("{} is not in [0, 1]", self.confidence),
            ));
        }
        Ok(())
    }
}

/// A RANSAC result.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RansacFit {
    /// The final least-squares refit (source px → destination px).
    pub transform: Transform2,
    /// Indices into the input pairs of `transform`'s inliers, ascending.
    pub inliers: Vec<usize>,
    /// Number of counted (non-degenerate) hypotheses evaluated.
    pub trials: u32,
}

/// Squared residual of pair `(s, d)` under the row-major matrix `m`;
/// `+∞` when `s` maps to infinity.
#[inline]
fn residual_sq(m: &[f64; 9], s: [f64; 2], d: [f64; 2]) -> f64 {
    let x = m[0] * s[0] + m[1] * s[1] + m[2];
    let y = m[3] * s[0] + m[4] * s[1] + m[5];
    let w = m[6] * s[0] + m[7] * s[1] + m[8];
    let (ex, ey) = if w == 1.0 {
        (x - d[0], y - d[1])
    } else if w.abs() > crate::geometry::transform2d::MIN_HOMOGENEOUS_W {
        (x / w - d[0], y / w - d[1])
    } else {
        return f64::INFINITY;
    };
    let r2 = ex * ex + ey * ey;
    if r2.is_nan() {
        f64::INFINITY
    } else {
        r2
    }
}

/// Inlier count and truncated cost `Σ min(r², thr²)` of `m` over all pairs.
fn score(m: &[f64; 9], src: &[[f64; 2]], dst: &[[f64; 2]], thr: f64) -> (usize, f64) {
    let thr2 = thr * thr;
    let (mut count, mut cost) = (0usize, 0.0f64);
    for (&s, &d) in src.iter().zip(dst) {
        let r2 = residual_sq(m, s, d);
        if r2.sqrt() < thr {
            count += 1;
        }
        cost += if r2 < thr2 { r2 } else { thr2 };
    }
    (count, cost)
}

/// Indices of the pairs with residual `< thr` under `m`, ascending.
fn inlier_set(m: &[f64; 9], src: &[[f64; 2]], dst: &[[f64; 2]], thr: f64) -> Vec<usize> {
    src.iter()
        .zip(dst)
        .enumerate()
        .filter(|(_, (&s, &d))| residual_sq(m, s, d).sqrt() < thr)
        .map(|(i, _)| i)
        .collect()
}

fn gather(pts: &[[f64; 2]], idx: &[usize]) -> Vec<[f64; 2]> {
    idx.iter().filter_map(|&i| pts.get(i).copied()).collect()
}

/// Robustly fits `params.model` mapping `src[i]` to `dst[i]` (see the module docs).
///
/// Returns `Ok(None)` — not enough evidence — when there are fewer pairs
/// than the model's minimal sample, when every sample drawn was degenerate,
/// or when the best hypothesis has no inlier beyond a minimal sample
/// (`≤ min_samples` inliers).
///
/// Deterministic: the same inputs and `params.seed` give the same result on
/// every platform.
///
/// # Errors
///
/// [`Error::BadInput`]: invalid `params`, `src.len() != dst.len()`, or a
/// non-finite coordinate.
///
/// # Example
///
/// ```
/// use skyloc::geometry::ransac::{ransac, RansacParams};
///
/// // A shift by (12, −5) px on a grid, with one pair far off.
/// let src: Vec<[f64; 2]> = (0..25).map(|i| [(i % 5) as f64 * 40.0, (i / 5) as f64 * 30.0]).collect();
/// let mut dst: Vec<[f64; 2]> = src.iter().map(|p| [p[0] + 12.0, p[1] - 5.0]).collect();
/// dst[7] = [400.0, 400.0];
/// let fit = ransac(&src, &dst, &RansacParams::default())?.expect("a consensus");
/// assert_eq!(fit.inliers.len(), 24);
/// assert!(!fit.inliers.contains(&7));
/// let p = fit.transform.apply([100.0, 100.0]).unwrap();
/// assert!((p[0] - 112.0).abs() < 1e-9 && (p[1] - 95.0).abs() < 1e-9);
/// # Ok::<(), skyloc::Error>(())
/// ```
pub fn ransac(
    src: &[[f64; 2]],
    dst: &[[f64; 2]],
    params: &RansacParams,
) -> Result<Option<RansacFit>> {
    ransac_with(src, dst, params, &|_| true)
}

/// [`ransac`] restricted to the transforms `admit` accepts (a prior on the
/// answer): a sampled hypothesis it rejects counts as a trial but is not
/// scored, and a least-squares refit it rejects is not taken, so the result
/// is the best-supported admissible transform (`None` when no admissible
/// hypothesis has more than the minimal sample's support).
///
/// # Errors
///
/// As [`ransac`].
pub fn ransac_with(
    src: &[[f64; 2]],
    dst: &[[f64; 2]],
    params: &RansacParams,
    admit: &dyn Fn(&Transform2) -> bool,
) -> Result<Option<RansacFit>> {
    check_input(src, dst, params)?;
    let model = params.model;
    let s = model.min_samples();
    if src.len() < s || s > MAX_SAMPLE_SIZE {
        return Ok(None);
    }
    let estimator =
        TransformEstimator { src, dst, model, threshold_px: params.threshold_px, admit };
    let max_draws = params.max_trials.saturating_mul(MAX_ATTEMPTS_PER_TRIAL);
    let mut budget = TrialBudget::new(params.max_trials, max_draws, s, params.confidence);
    let found = consensus(&estimator, &mut RandomSampler::new(params.seed), &mut budget);
    let Some((hypothesis, support)) = found.best else {
        return Ok(None);
    };
    if support.count <= s {
        return Ok(None);
    }
    let (transform, inliers) = estimator.refit(hypothesis);
    Ok(Some(RansacFit { transform, inliers, trials: budget.trials }))
}

/// [`RansacParams::validate`], equal lengths and finite coordinates.
fn check_input(src: &[[f64; 2]], dst: &[[f64; 2]], params: &RansacParams) -> Result<()> {
    params.validate()?;
    if src.len() != dst.len() {
        return Err(Error::bad_input(
            "RANSAC",
            format!("{} source points but {} destination points", src.len(), dst.len()),
        ));
    }
    if !src.iter().chain(dst).all(|p| p[0].is_finite() && p[1].is_finite()) {
        return Err(Error::bad_input("RANSAC", "a point coordinate is not finite"));
    }
    Ok(())
}

/// The 2-D transform model of `model` fitted to pairs `src[i] → dst[i]`.
struct TransformEstimator<'a> {
    src: &'a [[f64; 2]],
    dst: &'a [[f64; 2]],
    model: TransformModel,
    threshold_px: f64,
    admit: &'a dyn Fn(&Transform2) -> bool,
}

impl Estimator for TransformEstimator<'_> {
    type Model = Transform2;
    type Hypotheses = Option<Transform2>;

    fn len(&self) -> usize {
        self.src.len()
    }

    fn sample_size(&self) -> usize {
        self.model.min_samples()
    }

    /// The exact fit of the sample; `None` when it is degenerate.
    fn hypotheses(&self, sample: &[usize]) -> Option<Transform2> {
        let (mut ss, mut sd) = ([[0.0f64; 2]; MAX_SAMPLE_SIZE], [[0.0f64; 2]; MAX_SAMPLE_SIZE]);
        for (k, &i) in sample.iter().enumerate() {
            if let (Some(a), Some(b), Some(ps), Some(pd)) =
                (self.src.get(i), self.dst.get(i), ss.get_mut(k), sd.get_mut(k))
            {
                *ps = *a;
                *pd = *b;
            }
        }
        let k = sample.len();
        fit(self.model, &ss[..k], &sd[..k]).ok()
    }

    fn admits(&self, t: &Transform2) -> bool {
        (self.admit)(t)
    }

    fn support(&self, t: &Transform2) -> Support {
        let (count, cost) = score(&t.to_row_major(), self.src, self.dst, self.threshold_px);
        Support { count, cost }
    }
}

impl TransformEstimator<'_> {
    /// Least-squares refits of `hypothesis` on its inliers, LO-RANSAC style
    /// (module docs): the final transform and its inliers.
    fn refit(&self, hypothesis: Transform2) -> (Transform2, Vec<usize>) {
        let (src, dst, thr) = (self.src, self.dst, self.threshold_px);
        let s = self.model.min_samples();
        let mut transform = hypothesis;
        let mut inliers = inlier_set(&transform.to_row_major(), src, dst, thr);
        for refit in 0..MAX_REFITS {
            let Ok(t) = fit(self.model, &gather(src, &inliers), &gather(dst, &inliers)) else {
                break;
            };
            if !(self.admit)(&t) {
                break;
            }
            let new_inliers = inlier_set(&t.to_row_major(), src, dst, thr);
            // The first refit replaces the hypothesis unless it loses all support;
            // later refits are kept only while the inlier count grows.
            let accept =
                if refit == 0 { new_inliers.len() > s } else { new_inliers.len() > inliers.len() };
            if !accept {
                break;
            }
            let grew = new_inliers.len() > inliers.len();
            transform = t;
            inliers = new_inliers;
            if !grew {
                break;
            }
        }
        (transform, inliers)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::transform2d::apply_matrix;
    use nalgebra::Matrix3;

    fn gauss(r: &mut SplitMix64) -> f64 {
        let u = r.next_f64().max(1e-300);
        let v = r.next_f64();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    fn truth(model: TransformModel) -> Matrix3<f64> {
        let (c, s) = (0.4f64.cos(), 0.4f64.sin());
        match model {
            TransformModel::Euclidean => Matrix3::new(c, -s, 60.0, s, c, -35.0, 0.0, 0.0, 1.0),
            TransformModel::Similarity => {
                Matrix3::new(0.8 * c, -0.8 * s, 60.0, 0.8 * s, 0.8 * c, -35.0, 0.0, 0.0, 1.0)
            }
            TransformModel::Affine => Matrix3::new(0.9, 0.15, 25.0, -0.2, 1.1, 40.0, 0.0, 0.0, 1.0),
            TransformModel::Projective => {
                Matrix3::new(0.95, 0.1, 20.0, -0.05, 1.05, 10.0, 3e-4, -2e-4, 1.0)
            }
        }
    }

    /// `n` pairs in a 500 px frame; a fraction `outliers` of them are uniform
    /// junk (at least 60 px off the model), the rest get σ = 1.5 px noise.
    fn data(
        seed: u64,
        n: usize,
        outliers: f64,
        m: &Matrix3<f64>,
    ) -> (Vec<[f64; 2]>, Vec<[f64; 2]>, Vec<usize>) {
        let mut r = SplitMix64::new(seed);
        let (mut src, mut dst, mut truth_inliers) = (vec![], vec![], vec![]);
        for i in 0..n {
            let p = [r.next_f64() * 500.0, r.next_f64() * 500.0];
            let q = apply_matrix(m, p).unwrap();
            if r.next_f64() < outliers {
                loop {
                    let o = [r.next_f64() * 600.0 - 50.0, r.next_f64() * 600.0 - 50.0];
                    if ((o[0] - q[0]).powi(2) + (o[1] - q[1]).powi(2)).sqrt() > 60.0 {
                        src.push(p);
                        dst.push(o);
                        break;
                    }
                }
            } else {
                src.push(p);
                dst.push([q[0] + 1.5 * gauss(&mut r), q[1] + 1.5 * gauss(&mut r)]);
                truth_inliers.push(i);
            }
        }
        (src, dst, truth_inliers)
    }

    fn corner_error(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        [[0.0, 0.0], [500.0, 0.0], [0.0, 500.0], [500.0, 500.0]]
            .iter()
            .map(|&p| {
                let (x, y) = (apply_matrix(a, p).unwrap(), apply_matrix(b, p).unwrap());
                ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2)).sqrt()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn recovers_every_model_under_heavy_outliers() {
        for model in TransformModel::ALL {
            for (seed, outliers) in [(1u64, 0.3), (2, 0.6)] {
                let m = truth(model);
                let (src, dst, good) = data(seed, 300, outliers, &m);
                let params = RansacParams { model, seed, ..Default::default() };
                let fit = ransac(&src, &dst, &params).unwrap().unwrap();
                let e = corner_error(&fit.transform.matrix, &m);
                assert!(e < 3.0, "{model} {outliers}: corner error {e}");
                assert_eq!(fit.inliers, good, "{model} {outliers}");
                assert_eq!(fit.transform.model, model);
                assert!(fit.trials >= 1 && fit.trials <= DEFAULT_MAX_TRIALS);
            }
        }
    }

    #[test]
    fn a_prior_keeps_the_best_admissible_consensus_over_a_larger_inadmissible_one() {
        // 60 % of the pairs follow a turn of 0.4 rad (23°), 30 % a near-identity
        // shift, 10 % are junk.
        let turned = truth(TransformModel::Euclidean);
        let shifted = Matrix3::new(1.0, 0.0, 12.0, 0.0, 1.0, -7.0, 0.0, 0.0, 1.0);
        let (mut src, mut dst, _) = data(8, 180, 0.15, &turned);
        let (s2, d2, good2) = data(9, 90, 0.0, &shifted);
        let offset = src.len();
        src.extend(s2);
        dst.extend(d2);
        let p = RansacParams { model: TransformModel::Affine, ..Default::default() };
        let free = ransac(&src, &dst, &p).unwrap().unwrap();
        assert!(corner_error(&free.transform.matrix, &turned) < 3.0);
        let small_turn = |t: &Transform2| {
            let m = &t.matrix;
            (m[(1, 0)] - m[(0, 1)]).atan2(m[(0, 0)] + m[(1, 1)]).abs() < 0.17
        };
        let fit = ransac_with(&src, &dst, &p, &small_turn).unwrap().unwrap();
        assert!(corner_error(&fit.transform.matrix, &shifted) < 3.0);
        // Every shifted pair, plus the few turned ones that happen to lie within 20 px of it.
        assert!(good2.iter().all(|i| fit.inliers.contains(&(i + offset))));
        assert!(fit.inliers.len() < good2.len() + 10, "{}", fit.inliers.len());
        assert!(small_turn(&fit.transform));
        assert!(ransac_with(&src, &dst, &p, &|_| false).unwrap().is_none());
    }

    #[test]
    fn same_seed_same_result_other_seed_same_answer() {
        let m = truth(TransformModel::Affine);
        let (src, dst, _) = data(5, 200, 0.5, &m);
        let p = RansacParams::default();
        let a = ransac(&src, &dst, &p).unwrap().unwrap();
        let b = ransac(&src, &dst, &p).unwrap().unwrap();
        assert_eq!(a, b);
        let c = ransac(&src, &dst, &RansacParams { seed: 99, ..p }).unwrap().unwrap();
        assert_eq!(a.inliers, c.inliers);
    }

    #[test]
    fn confidence_one_runs_all_trials_and_early_stop_runs_fewer() {
        let m = truth(TransformModel::Affine);
        let (src, dst, _) = data(6, 100, 0.2, &m);
        let all = RansacParams { confidence: 1.0, max_trials: 300, ..Default::default() };
        assert_eq!(ransac(&src, &dst, &all).unwrap().unwrap().trials, 300);
        let early = ransac(&src, &dst, &RansacParams::default()).unwrap().unwrap();
        assert!(early.trials < 50, "{}", early.trials);
    }

    #[test]
    fn too_few_pairs_and_no_support_are_none() {
        let p = RansacParams::default();
        let pts = [[0.0, 0.0], [10.0, 0.0]];
        assert_eq!(ransac(&pts, &pts, &p).unwrap(), None);
        assert_eq!(ransac(&[], &[], &p).unwrap(), None);
        // Exactly a minimal sample: fits perfectly but has no extra support.
        let src = [[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]];
        assert_eq!(ransac(&src, &src, &p).unwrap(), None);
        // Pure noise: no three-point hypothesis explains a fourth pair.
        let mut r = SplitMix64::new(3);
        let src: Vec<[f64; 2]> =
            (0..8).map(|i| [i as f64 * 60.0, (i * i % 7) as f64 * 70.0]).collect();
        let dst: Vec<[f64; 2]> = (0..8).map(|_| [r.next_f64() * 1e5, r.next_f64() * 1e5]).collect();
        assert_eq!(ransac(&src, &dst, &p).unwrap(), None);
        // All pairs identical: every sample is degenerate.
        let same = [[5.0, 5.0]; 10];
        assert_eq!(ransac(&same, &same, &p).unwrap(), None);
    }

    #[test]
    fn minimal_plus_one_and_collinear_inputs() {
        let m = truth(TransformModel::Affine);
        let src = [[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [80.0, 90.0]];
        let dst: Vec<[f64; 2]> = src.iter().map(|&p| apply_matrix(&m, p).unwrap()).collect();
        let fit = ransac(&src, &dst, &RansacParams::default()).unwrap().unwrap();
        assert_eq!(fit.inliers, vec![0, 1, 2, 3]);
        assert!(corner_error(&fit.transform.matrix, &m) < 1e-6);
        // Collinear data: affine samples are all degenerate.
        let line: Vec<[f64; 2]> = (0..20).map(|i| [i as f64, 2.0 * i as f64]).collect();
        assert_eq!(ransac(&line, &line, &RansacParams::default()).unwrap(), None);
        // ... but a similarity fits them.
        let sim = RansacParams { model: TransformModel::Similarity, ..Default::default() };
        assert_eq!(ransac(&line, &line, &sim).unwrap().unwrap().inliers.len(), 20);
    }

    #[test]
    fn degenerate_samples_are_redrawn() {
        // 60 % of the pairs are copies of one pair, so most samples contain a
        // repeated point and cannot be fitted; the good pairs still win.
        let m = truth(TransformModel::Affine);
        let (mut src, mut dst, _) = data(8, 40, 0.0, &m);
        let copy = (src[0], dst[0]);
        for _ in 0..60 {
            src.push(copy.0);
            dst.push(copy.1);
        }
        let fit = ransac(&src, &dst, &RansacParams::default()).unwrap().unwrap();
        assert_eq!(fit.inliers.len(), 100);
        assert!(corner_error(&fit.transform.matrix, &m) < 3.0);
    }

    #[test]
    fn threshold_is_strict() {
        // Identity data plus one pair exactly 20 px off: not an inlier.
        let mut src: Vec<[f64; 2]> =
            (0..10).map(|i| [(i * 37 % 11) as f64 * 40.0, (i * 13 % 7) as f64 * 60.0]).collect();
        let mut dst = src.clone();
        src.push([200.0, 200.0]);
        dst.push([220.0, 200.0]);
        let fit = ransac(&src, &dst, &RansacParams::default()).unwrap().unwrap();
        assert_eq!(fit.inliers, (0..10).collect::<Vec<_>>());
        let loose = RansacParams { threshold_px: 20.000001, ..Default::default() };
        assert_eq!(ransac(&src, &dst, &loose).unwrap().unwrap().inliers.len(), 11);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let p = RansacParams::default();
        let a = [[0.0, 0.0]; 5];
        assert!(ransac(&a, &a[..4], &p).is_err());
        let mut b = a;
        b[2][1] = f64::INFINITY;
        assert!(ransac(&a, &b, &p).is_err());
        for bad in [
            RansacParams { threshold_px: 0.0, ..p.clone() },
            RansacParams { threshold_px: f64::NAN, ..p.clone() },
            RansacParams { max_trials: 0, ..p.clone() },
            RansacParams { max_trials: MAX_TRIALS_LIMIT + 1, ..p.clone() },
            RansacParams { confidence: 1.5, ..p.clone() },
        ] {
            assert!(matches!(ransac(&a, &a, &bad), Err(Error::BadInput { .. })));
        }
    }
}

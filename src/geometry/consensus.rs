//! The sample-consensus engine every robust estimator of the crate runs on
//! (in the style of rust-cv's `sample-consensus`): the 2-D transform RANSAC
//! ([`crate::geometry::ransac`]), the planar PnP RANSAC
//! ([`crate::geometry::pnp`]) and the nadir PnP
//! ([`crate::geometry::pnp::nadir`]).
//!
//! * An [`Estimator`] turns a minimal sample (indices into its data) into
//!   zero or more hypotheses, says which it admits (a prior, cheirality) and
//!   scores them ([`Support`]).
//! * A [`Sampler`] draws the samples: [`RandomSampler`] (seeded
//!   [`SplitMix64`]) or [`AllPairs`] (every pair once, in order).
//! * A [`Budget`] decides when to stop: [`TrialBudget`] (scikit-image style,
//!   degenerate samples redrawn) or [`SampleBudget`] (OpenCV style, every
//!   sample counts, a floor of samples before the adaptive stop).
//!
//! [`consensus`] runs the loop: draw, form hypotheses, admit, score, keep the
//! best. The best hypothesis has the most inliers; ties go to the lower cost
//! (the first one found keeps a tie of both). Both budgets shrink with the
//! best inlier ratio by [`required_trials`].

use crate::rng::SplitMix64;

/// Largest minimal sample the engine draws.
pub const MAX_SAMPLE_SIZE: usize = 4;

/// Inlier count and tie-breaking cost of a hypothesis (lower cost wins a tie).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Support {
    /// Number of inliers.
    pub count: usize,
    /// Cost compared between hypotheses with equal counts (lower is better).
    pub cost: f64,
}

impl Support {
    /// Whether this support wins over `other`: more inliers, or as many at a
    /// strictly lower cost.
    pub fn beats(&self, other: &Support) -> bool {
        self.count > other.count || (self.count == other.count && self.cost < other.cost)
    }
}

/// A model family fitted from minimal samples of some data set.
pub trait Estimator {
    /// One hypothesis.
    type Model;
    /// The hypotheses of one sample.
    type Hypotheses: IntoIterator<Item = Self::Model>;

    /// Number of data points (samples index `0..len`).
    fn len(&self) -> usize;

    /// Whether there are no data points.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Points in a minimal sample (1 ..= [`MAX_SAMPLE_SIZE`]).
    fn sample_size(&self) -> usize;

    /// The hypotheses of the minimal sample `sample` (distinct indices);
    /// none when the sample is degenerate.
    fn hypotheses(&self, sample: &[usize]) -> Self::Hypotheses;

    /// Whether `model` may compete (a prior on the answer, cheirality);
    /// rejected hypotheses are counted ([`Consensus::rejected`]) but not scored.
    fn admits(&self, _model: &Self::Model) -> bool {
        true
    }

    /// Support of `model` over all the data.
    fn support(&self, model: &Self::Model) -> Support;
}

/// Draws minimal samples.
pub trait Sampler {
    /// Fills `sample` with distinct indices below `n`; `false` when there is
    /// no further sample (then the loop ends).
    fn draw(&mut self, n: usize, sample: &mut [usize]) -> bool;
}

/// Uniform random samples from a seeded [`SplitMix64`].
#[derive(Clone, Debug)]
pub struct RandomSampler(pub SplitMix64);

impl RandomSampler {
    /// A sampler whose stream is fully determined by `seed`.
    pub fn new(seed: u64) -> Self {
        RandomSampler(SplitMix64::new(seed))
    }
}

impl Sampler for RandomSampler {
    fn draw(&mut self, n: usize, sample: &mut [usize]) -> bool {
        self.0.distinct_indices(n, sample)
    }
}

/// Every pair `(i, j)`, `i < j`, once, in lexicographic order (samples of two).
#[derive(Clone, Debug, Default)]
pub struct AllPairs {
    next: [usize; 2],
}

impl AllPairs {
    /// The pairs from `(0, 1)` on.
    pub fn new() -> Self {
        AllPairs { next: [0, 1] }
    }
}

impl Sampler for AllPairs {
    fn draw(&mut self, n: usize, sample: &mut [usize]) -> bool {
        let [i, j] = self.next;
        if i + 1 >= n || sample.len() != 2 {
            return false;
        }
        sample.copy_from_slice(&[i, j]);
        self.next = if j + 1 == n { [i + 1, i + 2] } else { [i, j + 1] };
        true
    }
}

/// When the sampling loop stops. The engine reports every event to it.
pub trait Budget {
    /// Whether to draw another sample.
    fn more(&self) -> bool;
    /// A sample was drawn.
    fn drawn(&mut self) {}
    /// The sample drawn gave at least one hypothesis (it is not degenerate).
    fn fitted(&mut self) {}
    /// A hypothesis was not admitted.
    fn rejected(&mut self) {}
    /// A new best hypothesis has `inlier_ratio` of the data as inliers.
    fn improved(&mut self, inlier_ratio: f64);
}

/// How [`required_trials`] turns `log(1 − p) / log(1 − wˢ)` into a count
/// (both stop once an all-inlier sample has been drawn with probability `p`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrialFormula {
    /// The real-valued count, `log1p(−p) / log1p(−pow(w, s))`: `+∞` when
    /// `p ≥ 1`, `w ≤ 0`, either is NaN or `wˢ` underflows; 0 when `w ≥ 1`
    /// or `p ≤ 0`. A loop running while `trials < count` draws `⌈count⌉`.
    Exact,
    /// OpenCV's `RANSACUpdateNumIters`: `w` clamped to `[0, 1]`, `wˢ` by
    /// repeated multiplication, `log(max(1 − p, MIN_POSITIVE)) / log(1 − wˢ)`
    /// rounded to the nearest integer, and `max` when the count would
    /// reach it; 0 when `1 − wˢ` is below `MIN_POSITIVE`.
    OpenCv {
        /// The largest count returned.
        max: u64,
    },
}

/// The number of samples after which, with inlier ratio `inlier_ratio`
/// (`w`) and `sample_size` (`s`) points per sample, an all-inlier sample has
/// been drawn with probability `confidence` (`p`), computed as `formula`
/// says.
pub fn required_trials(
    formula: TrialFormula,
    confidence: f64,
    inlier_ratio: f64,
    sample_size: usize,
) -> f64 {
    match formula {
        TrialFormula::Exact => exact_trials(confidence, inlier_ratio, sample_size),
        TrialFormula::OpenCv { max } => {
            opencv_trials(confidence, inlier_ratio, sample_size, max) as f64
        }
    }
}

fn exact_trials(confidence: f64, inlier_ratio: f64, sample_size: usize) -> f64 {
    if confidence.is_nan() || inlier_ratio.is_nan() || confidence >= 1.0 {
        return f64::INFINITY;
    }
    if confidence <= 0.0 || inlier_ratio >= 1.0 {
        return 0.0;
    }
    if inlier_ratio <= 0.0 {
        return f64::INFINITY;
    }
    let ws = libm::pow(inlier_ratio, sample_size as f64);
    let den = libm::log1p(-ws);
    if den.is_nan() || den >= 0.0 {
        return f64::INFINITY;
    }
    libm::log1p(-confidence) / den
}

fn opencv_trials(confidence: f64, inlier_ratio: f64, sample_size: usize, max: u64) -> u64 {
    let w = inlier_ratio.clamp(0.0, 1.0);
    let num = (1.0 - confidence.clamp(0.0, 1.0)).max(f64::MIN_POSITIVE);
    let all_inliers = (0..sample_size).fold(1.0, |p, _| p * w);
    let denom = 1.0 - all_inliers;
    if denom < f64::MIN_POSITIVE {
        return 0;
    }
    let (num, denom) = (libm::log(num), libm::log(denom));
    if denom >= 0.0 || -num >= max as f64 * -denom {
        max
    } else {
        libm::round(num / denom) as u64
    }
}

/// scikit-image's budget: at most `max_trials` fitted (non-degenerate)
/// samples, shrunk to [`TrialFormula::Exact`] of the best inlier ratio;
/// degenerate samples are redrawn, at most `max_draws` draws in all.
#[derive(Clone, Debug)]
pub struct TrialBudget {
    /// Fitted samples so far.
    pub trials: u32,
    draws: u32,
    max_trials: u32,
    max_draws: u32,
    needed: f64,
    sample_size: usize,
    confidence: f64,
}

impl TrialBudget {
    /// A budget of `max_trials` fitted samples and `max_draws` draws.
    pub fn new(max_trials: u32, max_draws: u32, sample_size: usize, confidence: f64) -> Self {
        TrialBudget {
            trials: 0,
            draws: 0,
            max_trials,
            max_draws,
            needed: max_trials as f64,
            sample_size,
            confidence,
        }
    }
}

impl Budget for TrialBudget {
    fn more(&self) -> bool {
        (self.trials as f64) < self.needed
            && self.trials < self.max_trials
            && self.draws < self.max_draws
    }
    fn drawn(&mut self) {
        self.draws += 1;
    }
    fn fitted(&mut self) {
        self.trials += 1;
    }
    fn improved(&mut self, inlier_ratio: f64) {
        let r =
            required_trials(TrialFormula::Exact, self.confidence, inlier_ratio, self.sample_size);
        self.needed = self.needed.min(r);
    }
}

/// OpenCV's budget: at most `max_samples` samples drawn (degenerate ones
/// included), stopping once the samples counted reach
/// `max(`[`TrialFormula::OpenCv`]` of the best inlier ratio, min_samples)`.
#[derive(Clone, Debug)]
pub struct SampleBudget {
    /// Samples drawn so far.
    pub samples: u64,
    /// Rejected hypotheses not counted towards the adaptive stop.
    pub uncounted: u64,
    max_samples: u64,
    min_samples: u64,
    needed: u64,
    sample_size: usize,
    confidence: f64,
    count_rejected: bool,
}

impl SampleBudget {
    /// A budget of `max_samples` samples. With `count_rejected = false`, a
    /// rejected hypothesis (its sample had only that one) does not count
    /// towards the adaptive stop, which assumes every sample is scored.
    pub fn new(
        max_samples: u64,
        min_samples: u64,
        sample_size: usize,
        confidence: f64,
        count_rejected: bool,
    ) -> Self {
        SampleBudget {
            samples: 0,
            uncounted: 0,
            max_samples,
            min_samples,
            needed: max_samples,
            sample_size,
            confidence,
            count_rejected,
        }
    }
}

impl Budget for SampleBudget {
    fn more(&self) -> bool {
        self.samples < self.max_samples && self.samples - self.uncounted < self.needed
    }
    fn drawn(&mut self) {
        self.samples += 1;
    }
    fn rejected(&mut self) {
        if !self.count_rejected {
            self.uncounted += 1;
        }
    }
    fn improved(&mut self, inlier_ratio: f64) {
        let formula = TrialFormula::OpenCv { max: self.max_samples };
        let r = required_trials(formula, self.confidence, inlier_ratio, self.sample_size) as u64;
        self.needed = self.needed.min(r.max(self.min_samples));
    }
}

/// What [`consensus`] found.
#[derive(Clone, Debug)]
pub struct Consensus<M> {
    /// The best admitted hypothesis and its support, if any was admitted.
    pub best: Option<(M, Support)>,
    /// Hypotheses the estimator did not admit.
    pub rejected: usize,
}

/// Runs the sample-consensus loop of `estimator` with samples from
/// `sampler` until `budget` stops it or the sampler runs out.
///
/// Each sample is drawn into a buffer of `estimator.sample_size()` indices;
/// every hypothesis of a sample is admitted or rejected, then scored; a
/// hypothesis whose [`Support`] [beats](Support::beats) the best so far
/// replaces it and reports its inlier ratio (`count / len`) to the budget.
pub fn consensus<E, S, B>(estimator: &E, sampler: &mut S, budget: &mut B) -> Consensus<E::Model>
where
    E: Estimator,
    S: Sampler,
    B: Budget,
{
    let n = estimator.len();
    let mut buffer = [0usize; MAX_SAMPLE_SIZE];
    let sample = &mut buffer[..estimator.sample_size().min(MAX_SAMPLE_SIZE)];
    let mut out = Consensus { best: None, rejected: 0 };
    while budget.more() {
        if !sampler.draw(n, sample) {
            break;
        }
        budget.drawn();
        let mut fitted = false;
        for model in estimator.hypotheses(sample) {
            if !fitted {
                fitted = true;
                budget.fitted();
            }
            if !estimator.admits(&model) {
                out.rejected += 1;
                budget.rejected();
                continue;
            }
            let support = estimator.support(&model);
            if out.best.as_ref().is_none_or(|(_, b)| support.beats(b)) {
                budget.improved(support.count as f64 / n as f64);
                out.best = Some((model, support));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_trial_count() {
        let exact = |w, s, p| required_trials(TrialFormula::Exact, p, w, s);
        // w = 0.5, s = 3, p = 0.99: log(0.01) / log(0.875) ≈ 34.4875.
        assert!((exact(0.5, 3, 0.99) - 34.487547).abs() < 1e-5);
        assert_eq!(exact(1.0, 3, 0.99), 0.0);
        assert_eq!(exact(0.0, 3, 0.99), f64::INFINITY);
        assert_eq!(exact(0.5, 3, 1.0), f64::INFINITY);
        assert_eq!(exact(1e-200, 4, 0.99), f64::INFINITY);
    }

    #[test]
    fn opencv_trial_count() {
        let cv = |p, w, s| required_trials(TrialFormula::OpenCv { max: 5000 }, p, w, s);
        assert_eq!(cv(0.99, 1.0, 4), 0.0);
        // log(0.01) / log(1 − 0.5⁴) = 71.4.
        assert_eq!(cv(0.99, 0.5, 4), 71.0);
        assert_eq!(cv(0.99, 0.5, 2), 16.0);
        assert_eq!(cv(0.99, 0.0, 4), 5000.0);
        assert_eq!(cv(0.99, 0.05, 4), 5000.0);
    }

    #[test]
    fn all_pairs_in_order() {
        let mut s = AllPairs::new();
        let mut pair = [0usize; 2];
        let mut seen = Vec::new();
        while s.draw(4, &mut pair) {
            seen.push(pair);
        }
        assert_eq!(seen, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]);
        assert!(!AllPairs::new().draw(1, &mut pair));
    }

    /// Points on the line y = 2x with a few off it; a model is a slope
    /// through the origin from one point.
    struct Slope(Vec<[f64; 2]>);

    impl Estimator for Slope {
        type Model = f64;
        type Hypotheses = Option<f64>;
        fn len(&self) -> usize {
            self.0.len()
        }
        fn sample_size(&self) -> usize {
            1
        }
        fn hypotheses(&self, sample: &[usize]) -> Option<f64> {
            let p = self.0[sample[0]];
            (p[0] != 0.0).then(|| p[1] / p[0])
        }
        fn support(&self, m: &f64) -> Support {
            let r: Vec<f64> = self.0.iter().map(|p| (p[1] - m * p[0]).abs()).collect();
            let count = r.iter().filter(|&&e| e < 0.1).count();
            Support { count, cost: r.iter().sum() }
        }
    }

    #[test]
    fn the_engine_keeps_the_best_supported_hypothesis() {
        let mut pts: Vec<[f64; 2]> = (1..20).map(|i| [i as f64, 2.0 * i as f64]).collect();
        pts.extend([[1.0, 5.0], [2.0, -1.0], [0.0, 3.0]]);
        let est = Slope(pts);
        let mut budget = SampleBudget::new(200, 0, 1, 0.99, true);
        let found = consensus(&est, &mut RandomSampler::new(1), &mut budget);
        let (m, s) = found.best.unwrap();
        assert_eq!((m, s.count), (2.0, 19));
        assert!(budget.samples < 200, "{}", budget.samples);
        let mut trials = TrialBudget::new(50, 500, 1, 1.0);
        consensus(&est, &mut RandomSampler::new(2), &mut trials);
        assert_eq!(trials.trials, 50);
    }
}

//! The RANSAC search over 2-point samples, restricted by the prior.

use crate::geometry::consensus::{
    consensus, AllPairs, Estimator, RandomSampler, SampleBudget, Sampler, Support,
};
use crate::geometry::pnp::PnpParams;

use super::prior::NadirPrior;
use super::similarity::{fit, Problem, Similarity};
use super::NADIR_SAMPLE_SIZE;

/// What the search found.
pub(super) struct Found {
    /// The most-supported admitted similarity (ties: smaller inlier error sum).
    pub(super) best: Option<Similarity>,
    /// Samples drawn.
    pub(super) iterations: u32,
    /// Samples whose similarity the prior rejected.
    pub(super) out_of_range: usize,
}

/// RANSAC over 2-point samples (module docs of [`super`]): every pair, in
/// order, when there are no more pairs than `params.max_iterations`, else
/// random samples under the sample budget of [`crate::geometry::pnp`].
/// Samples the prior rejects do not count towards the adaptive stop (it
/// assumes every sample is scored); `max_iterations` still bounds all
/// samples drawn.
pub(super) fn search(
    problem: &Problem,
    params: &PnpParams,
    prior: &NadirPrior,
    thr2: f64,
) -> Found {
    let n = problem.ground.len();
    let max_iter = u64::from(params.max_iterations.max(1));
    let estimator = NadirSimilarity { problem, prior, thr2 };
    let all_pairs = n.saturating_mul(n.saturating_sub(1)) / 2;
    if all_pairs <= max_iter as usize {
        // No adaptive stop: the floor is the whole budget.
        let budget =
            SampleBudget::new(max_iter, max_iter, NADIR_SAMPLE_SIZE, params.confidence, false);
        run(&estimator, AllPairs::new(), budget)
    } else {
        let min = u64::from(params.min_iterations);
        let budget = SampleBudget::new(max_iter, min, NADIR_SAMPLE_SIZE, params.confidence, false);
        run(&estimator, RandomSampler::new(params.seed), budget)
    }
}

fn run(estimator: &NadirSimilarity, mut sampler: impl Sampler, mut budget: SampleBudget) -> Found {
    let found = consensus(estimator, &mut sampler, &mut budget);
    Found {
        best: found.best.map(|(s, _)| s),
        iterations: budget.samples.min(u64::from(u32::MAX)) as u32,
        out_of_range: found.rejected,
    }
}

/// The nadir similarity of 2-point samples, admitted by a prior.
struct NadirSimilarity<'a, 'c> {
    problem: &'a Problem<'c>,
    prior: &'a NadirPrior,
    thr2: f64,
}

impl Estimator for NadirSimilarity<'_, '_> {
    type Model = Similarity;
    type Hypotheses = Option<Similarity>;

    fn len(&self) -> usize {
        self.problem.ground.len()
    }

    fn sample_size(&self) -> usize {
        NADIR_SAMPLE_SIZE
    }

    /// The exact similarity; `None` when the two ground points coincide.
    fn hypotheses(&self, sample: &[usize]) -> Option<Similarity> {
        fit(self.problem, sample)
    }

    fn admits(&self, s: &Similarity) -> bool {
        self.prior.admits(s.height_m(), s.heading_deg())
    }

    /// Inliers (squared pixel error ≤ `thr2`) and their squared error sum.
    fn support(&self, s: &Similarity) -> Support {
        let inl = self.problem.inliers(s, self.thr2);
        let cost: f64 = inl.iter().map(|&i| self.problem.error2(s, i)).sum();
        Support { count: inl.len(), cost }
    }
}

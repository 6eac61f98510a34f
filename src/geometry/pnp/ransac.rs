//! The RANSAC sample loop over minimal planar samples.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in the parent
// module: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::geometry::consensus::{consensus, Estimator, RandomSampler, SampleBudget, Support};

use super::ippe::ippe_poses;
use super::params::{PnpParams, MIN_SAMPLE_SHAPE, MIN_SAMPLE_SIZE};
use super::problem::{LocalPose, Problem};

/// The best RANSAC hypothesis and its support.
pub(super) struct Hypothesis {
    /// Pose in the problem's local frame.
    pub(super) pose: LocalPose,
    /// Its inliers.
    pub(super) count: usize,
}

/// What the RANSAC loop found.
pub(super) struct RansacResult {
    /// The most-supported hypothesis (ties: smaller inlier error sum).
    pub(super) best: Option<Hypothesis>,
    /// Samples drawn, degenerate ones included.
    pub(super) iterations: u32,
    /// Hypotheses dropped for a sample point behind the camera or the camera
    /// not above the plane.
    pub(super) cheirality_failures: usize,
}

/// RANSAC over minimal 4-point samples (module docs of [`super`]): the whole
/// budget of `params.max_iterations` samples, or fewer by OpenCV's adaptive
/// rule once `params.min_iterations` have been drawn. `thr2` is the squared
/// inlier threshold in pixels².
pub(super) fn run_ransac(problem: &Problem, params: &PnpParams, thr2: f64) -> RansacResult {
    let estimator = PlanarPose { problem, thr2 };
    let mut budget = SampleBudget::new(
        u64::from(params.max_iterations),
        u64::from(params.min_iterations),
        MIN_SAMPLE_SIZE,
        params.confidence,
        true,
    );
    let found = consensus(&estimator, &mut RandomSampler::new(params.seed), &mut budget);
    RansacResult {
        best: found.best.map(|(h, s)| Hypothesis { pose: h.pose, count: s.count }),
        iterations: budget.samples.min(u32::MAX as u64) as u32,
        cheirality_failures: found.rejected,
    }
}

/// A pose hypothesis with the minimal sample it came from.
struct SampledPose {
    pose: LocalPose,
    sample: [usize; MIN_SAMPLE_SIZE],
}

/// The planar pose from 4 correspondences: both IPPE poses of the sample.
struct PlanarPose<'a, 'c> {
    problem: &'a Problem<'c>,
    thr2: f64,
}

impl Estimator for PlanarPose<'_, '_> {
    type Model = SampledPose;
    type Hypotheses = std::iter::Flatten<std::array::IntoIter<Option<SampledPose>, 2>>;

    fn len(&self) -> usize {
        self.problem.world.len()
    }

    fn sample_size(&self) -> usize {
        MIN_SAMPLE_SIZE
    }

    /// Both IPPE poses; none when three sample points are nearly collinear
    /// in the world or the image ([`MIN_SAMPLE_SHAPE`]).
    fn hypotheses(&self, sample: &[usize]) -> Self::Hypotheses {
        let problem = self.problem;
        let none = [None, None].into_iter().flatten();
        let Ok(sample) = <[usize; MIN_SAMPLE_SIZE]>::try_from(sample) else {
            return none;
        };
        let world: [[f64; 2]; 4] = sample.map(|i| [problem.world[i].x, problem.world[i].y]);
        let image: [[f64; 2]; 4] = sample.map(|i| problem.uv[i]);
        if sample_is_degenerate(&world) || sample_is_degenerate(&image) {
            return none;
        }
        let poses = ippe_poses(problem, &sample);
        poses.map(|p| p.map(|pose| SampledPose { pose, sample })).into_iter().flatten()
    }

    /// Every sample point in front of the camera, the camera above the plane.
    fn admits(&self, h: &SampledPose) -> bool {
        let (world, pose) = (&self.problem.world, &h.pose);
        let in_front = h.sample.iter().all(|&i| (pose.r * (world[i] - pose.c)).z > 0.0);
        in_front && pose.c.z > 0.0
    }

    /// Inliers (squared error ≤ `thr2`, in front) and their error sum.
    fn support(&self, h: &SampledPose) -> Support {
        let (count, cost) = self.problem.score(&h.pose, self.thr2);
        Support { count, cost }
    }
}

/// True when some three of the four points are nearly collinear
/// ([`MIN_SAMPLE_SHAPE`]) or two coincide.
pub(super) fn sample_is_degenerate(p: &[[f64; 2]; 4]) -> bool {
    const TRIPLES: [[usize; 3]; 4] = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]];
    TRIPLES.iter().any(|&[i, j, k]| {
        let (a, b, c) = (p[i], p[j], p[k]);
        let cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        let d2 = |u: [f64; 2], v: [f64; 2]| {
            let (dx, dy) = (u[0] - v[0], u[1] - v[1]);
            dx * dx + dy * dy
        };
        let longest = d2(a, b).max(d2(a, c)).max(d2(b, c));
        !(longest > 0.0) || cross.abs() < MIN_SAMPLE_SHAPE * longest
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use crate::geometry::pnp::test_support::*;
    use crate::geometry::pnp::*;

    #[test]
    fn same_seed_same_result() {
        let cam = cam1000();
        let truth = look_pose(10.0, 30.0, [3.0, 4.0, 50.0]);
        let s = scene(&cam, &truth, 200, 1.0, 0.5, 9);
        let p = PnpParams { seed: 42, ..params_for(&cam) };
        let a = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        let b = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        assert_eq!(a, b);
        let c = solve_planar_pnp(&s.corr, &cam, &PnpParams { seed: 43, ..p }).unwrap();
        let (sa, sc) = (a.solved().unwrap(), c.solved().unwrap());
        assert!(dist(sa.centre_m, sc.centre_m) < 0.05);
    }

    #[test]
    fn the_whole_sample_budget_is_spent_unless_the_adaptive_stop_is_allowed() {
        let cam = cam1000();
        let truth = look_pose(30.0, 20.0, [5.0, -3.0, 80.0]);
        let s = scene(&cam, &truth, 120, 0.5, 0.3, 7);
        let solve = |p: &PnpParams| match solve_planar_pnp(&s.corr, &cam, p).unwrap() {
            PnpOutcome::Solved(sol) => sol,
            other => panic!("{other:?}"),
        };
        let whole = solve(&params_for(&cam));
        assert_eq!(whole.iterations, DEFAULT_MAX_ITERATIONS);
        let adaptive = solve(&PnpParams { min_iterations: 0, ..params_for(&cam) });
        assert!(adaptive.iterations < 200, "{} samples", adaptive.iterations);
        assert!(whole.inliers.len() >= adaptive.inliers.len());
    }
}

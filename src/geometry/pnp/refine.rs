//! Levenberg–Marquardt refinement of the reprojection error on the inliers.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in the parent
// module: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix6, Vector3, Vector6};

use crate::geometry::linalg::exp_so3;

use super::ippe::ippe_poses;
use super::params::{MAX_INLIER_REFINEMENTS, MIN_SAMPLE_SIZE};
use super::problem::{LocalPose, Problem};

/// Relative decrease of the LM cost below which LM stops.
const LM_COST_TOLERANCE: f64 = 1e-15;

/// Initial and limiting Marquardt damping factors.
const LM_INITIAL_DAMPING: f64 = 1e-3;
const LM_MAX_DAMPING: f64 = 1e10;

/// Normal equations of the reprojection residuals `r = p − π(K·R·(X − C))`
/// over `idx`, for the parameters (δ, C) with `R ← exp(δ)·R`: `(JᵀJ, Jᵀr,
/// SSR)`. `None` when a point is not in front of the camera.
pub(super) fn normal_equations(
    problem: &Problem,
    pose: &LocalPose,
    idx: &[usize],
) -> Option<(Matrix6<f64>, Vector6<f64>, f64)> {
    let (fx, fy) = (problem.camera.fx, problem.camera.fy);
    let mut jtj = Matrix6::zeros();
    let mut jtr = Vector6::zeros();
    let mut ssr = 0.0;
    for &i in idx {
        let p = pose.r * (problem.world[i] - pose.c);
        if !(p.z > 0.0) {
            return None;
        }
        let iz = 1.0 / p.z;
        let (xn, yn) = (p.x * iz, p.y * iz);
        let rx = fx * (problem.uv[i][0] - xn);
        let ry = fy * (problem.uv[i][1] - yn);
        // dπ/dp rows; dp/dθ = [−[p]× | −R].
        let du = Vector3::new(fx * iz, 0.0, -fx * xn * iz);
        let dv = Vector3::new(0.0, fy * iz, -fy * yn * iz);
        // Row of dπ/dθ: dᵀ·(−[p]×) = (p × d)ᵀ and dᵀ·(−R) = −(Rᵀd)ᵀ; J = −that.
        let row = |d: Vector3<f64>| {
            let rot = p.cross(&d);
            let cen = pose.r.transpose() * d;
            Vector6::new(-rot.x, -rot.y, -rot.z, cen.x, cen.y, cen.z)
        };
        let (ju, jv) = (row(du), row(dv));
        jtj += ju * ju.transpose() + jv * jv.transpose();
        jtr += ju * rx + jv * ry;
        ssr += rx * rx + ry * ry;
    }
    Some((jtj, jtr, ssr))
}

pub(super) fn ssr_only(problem: &Problem, pose: &LocalPose, idx: &[usize]) -> Option<f64> {
    let mut s = 0.0;
    for &i in idx {
        s += problem.sq_error(pose, i)?;
    }
    Some(s)
}

pub(super) struct LmFit {
    pub(super) pose: LocalPose,
    pub(super) inliers: Vec<usize>,
    pub(super) ssr: f64,
    pub(super) jtj: Matrix6<f64>,
}

/// Levenberg–Marquardt on the correspondences `idx` from `init`.
pub(super) fn levenberg_marquardt(
    problem: &Problem,
    init: LocalPose,
    idx: &[usize],
    max_iter: u32,
) -> Option<LmFit> {
    let mut pose = init;
    let (mut jtj, mut jtr, mut ssr) = normal_equations(problem, &pose, idx)?;
    let mut lambda = LM_INITIAL_DAMPING;
    for _ in 0..max_iter {
        let mut accepted = None;
        while lambda <= LM_MAX_DAMPING {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&-jtr);
            let cand = LocalPose {
                r: exp_so3(&Vector3::new(step[0], step[1], step[2])) * pose.r,
                c: pose.c + Vector3::new(step[3], step[4], step[5]),
            };
            match ssr_only(problem, &cand, idx) {
                Some(s) if s < ssr => {
                    accepted = Some((cand, s));
                    lambda = (lambda * 0.1).max(1e-15);
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        let Some((cand, s)) = accepted else { break };
        let decrease = ssr - s;
        pose = cand;
        (jtj, jtr, ssr) = normal_equations(problem, &pose, idx)?;
        if decrease <= LM_COST_TOLERANCE * ssr {
            break;
        }
    }
    Some(LmFit { pose, inliers: idx.to_vec(), ssr, jtj })
}

/// LM from the RANSAC pose and from both IPPE poses of its inliers, keeping
/// the lowest cost; then recompute inliers and re-run while the set changes.
pub(super) fn refine(
    problem: &Problem,
    start: LocalPose,
    thr2: f64,
    max_iter: u32,
) -> Option<LmFit> {
    let inliers = problem.inliers(&start, thr2);
    if inliers.len() < MIN_SAMPLE_SIZE {
        return None;
    }
    let mut starts = vec![start];
    starts.extend(ippe_poses(problem, &inliers).into_iter().flatten().filter(|p| p.c.z > 0.0));
    let mut fit = starts
        .into_iter()
        .filter_map(|s| levenberg_marquardt(problem, s, &inliers, max_iter))
        .min_by(|a, b| a.ssr.total_cmp(&b.ssr))?;
    for _ in 0..MAX_INLIER_REFINEMENTS {
        let next = problem.inliers(&fit.pose, thr2);
        if next == fit.inliers || next.len() < MIN_SAMPLE_SIZE {
            break;
        }
        match levenberg_marquardt(problem, fit.pose, &next, max_iter) {
            Some(f) => fit = f,
            None => break,
        }
    }
    Some(fit)
}

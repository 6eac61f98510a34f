//! Position covariance of a solution: first order at the optimum and the
//! delete-one-photo-region jackknife.

use crate::imagery::camera::Camera;

use super::outcome::PnpSolution;
use super::params::MIN_SAMPLE_SIZE;
use super::problem::Problem;
use super::refine::{levenberg_marquardt, LmFit};

/// Cells per side of the photo grid that groups a solution's inliers for the
/// jackknife ([`PnpSolution::jackknife_covariance_en_m2`]): coarse enough
/// that each cell holds a region's shared error, fine enough to have several
/// groups when the map covers part of the photo (the Brighton edge photos'
/// inliers fill 3–5 of the 9 cells).
pub const JACKKNIFE_GRID: u32 = 3;

/// Fewest groups (cells holding inliers) a jackknife needs.
pub const JACKKNIFE_MIN_GROUPS: usize = 3;

/// The inliers left when each [`JACKKNIFE_GRID`]² photo cell's are left
/// out, one list per cell that holds any; `px(i)` is inlier `i`'s pixel in
/// `camera`'s image (cells clamp pixels outside it).
pub(crate) fn leave_one_cell_out(
    inliers: &[usize],
    px: impl Fn(usize) -> [f64; 2],
    camera: &Camera,
) -> Vec<Vec<usize>> {
    let g = JACKKNIFE_GRID.max(1);
    let cell_of = |p: [f64; 2]| {
        let along = |v: f64, size: u32| {
            let t = ((v + 0.5) / f64::from(size.max(1)) * f64::from(g)).floor();
            if t.is_finite() {
                t.clamp(0.0, f64::from(g - 1)) as u32
            } else {
                0
            }
        };
        along(p[1], camera.height) * g + along(p[0], camera.width)
    };
    let cells: Vec<u32> = inliers.iter().map(|&i| cell_of(px(i))).collect();
    let mut present: Vec<u32> = cells.clone();
    present.sort_unstable();
    present.dedup();
    present
        .iter()
        .map(|&c| inliers.iter().zip(&cells).filter(|(_, &k)| k != c).map(|(&i, _)| i).collect())
        .collect()
}

/// Delete-one-group jackknife covariance `(g − 1)/g · Σ (cᵢ − c̄)(cᵢ − c̄)ᵀ`
/// of the `(east, north)` centres `centres` fitted without each of `g`
/// groups; `None` for fewer than [`JACKKNIFE_MIN_GROUPS`] centres or a
/// non-finite one.
pub fn jackknife_covariance(centres: &[[f64; 2]]) -> Option<[[f64; 2]; 2]> {
    let g = centres.len();
    if g < JACKKNIFE_MIN_GROUPS || centres.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    let n = g as f64;
    let mean = [0, 1].map(|k| centres.iter().map(|c| c[k]).sum::<f64>() / n);
    let mut cov = [[0.0; 2]; 2];
    for c in centres {
        let d = [c[0] - mean[0], c[1] - mean[1]];
        for (a, row) in cov.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate() {
                *v += (n - 1.0) / n * d[a] * d[b];
            }
        }
    }
    Some(cov)
}

pub(super) fn make_solution(
    problem: &Problem,
    fit: &LmFit,
    iterations: u32,
    max_iter: u32,
) -> PnpSolution {
    let centres: Vec<[f64; 2]> =
        leave_one_cell_out(&fit.inliers, |i| problem.px[i], problem.camera)
            .iter()
            .filter(|subset| subset.len() >= MIN_SAMPLE_SIZE)
            .filter_map(|subset| levenberg_marquardt(problem, fit.pose, subset, max_iter))
            .map(|f| [f.pose.c.x, f.pose.c.y])
            .collect();
    let pose = problem.to_world_pose(&fit.pose);
    let n = fit.inliers.len();
    let dof = (2 * n).saturating_sub(6).max(1) as f64;
    let sigma2 = fit.ssr / dof;
    let cov = fit.jtj.cholesky().map(|c| c.inverse() * sigma2);
    let covariance_en_m2 = match cov {
        Some(c) => [[c[(3, 3)], c[(3, 4)]], [c[(4, 3)], c[(4, 4)]]],
        None => [[f64::INFINITY, 0.0], [0.0, f64::INFINITY]],
    };
    PnpSolution {
        centre_m: pose.centre(),
        heading_deg: pose.heading_deg(),
        tilt_deg: pose.tilt_deg(),
        pose,
        inliers: fit.inliers.clone(),
        rmse_px: (fit.ssr / n.max(1) as f64).sqrt(),
        covariance_en_m2,
        jackknife_covariance_en_m2: jackknife_covariance(&centres),
        iterations,
    }
}

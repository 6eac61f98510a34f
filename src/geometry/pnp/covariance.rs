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

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::geometry::pnp::test_support::*;
    use crate::geometry::pnp::*;

    #[test]
    fn jackknife_covariance_is_the_scaled_scatter_of_the_group_fits() {
        let cov = jackknife_covariance(&[[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]).unwrap();
        let want = [[16.0 / 9.0, -8.0 / 9.0], [-8.0 / 9.0, 16.0 / 9.0]];
        for a in 0..2 {
            for b in 0..2 {
                assert!((cov[a][b] - want[a][b]).abs() < 1e-12, "{cov:?}");
            }
        }
        assert_eq!(jackknife_covariance(&[[0.0, 0.0], [1.0, 1.0]]), None);
        assert_eq!(jackknife_covariance(&[[0.0, 0.0], [1.0, 1.0], [f64::NAN, 0.0]]), None);
        // Groups are the photo cells that hold inliers; each list leaves one out.
        let cam = cam1000();
        let px = [[10.0, 10.0], [990.0, 10.0], [20.0, 20.0], [500.0, 740.0]];
        let sets = leave_one_cell_out(&[0, 1, 2, 3], |i| px[i], &cam);
        assert_eq!(sets, vec![vec![1, 3], vec![0, 2, 3], vec![0, 1, 2]]);
    }

    #[test]
    fn a_shared_error_in_part_of_the_view_is_covered_by_the_jackknife_only() {
        // A tilted view whose left third sees ground registered 3 m off (a tile
        // misplaced, or matches on a roof): the pose moves by more than the
        // first-order covariance of 1 px noise allows; the region jackknife sees it.
        let cam = cam1000();
        let truth = look_pose(30.0, 25.0, [0.0, 0.0, 80.0]);
        let mut sc = scene(&cam, &truth, 240, 1.0, 0.0, 11);
        for c in sc.corr.iter_mut().filter(|c| c.image_px[0] < 333.0) {
            c.world_m[1] += 3.0;
        }
        let out = solve_planar_pnp(&sc.corr, &cam, &params_for(&cam)).unwrap();
        let PnpOutcome::Solved(s) = out else { panic!("{out:?}") };
        let err = (s.centre_m[0] - truth.centre()[0]).hypot(s.centre_m[1] - truth.centre()[1]);
        let sigma = |c: [[f64; 2]; 2]| {
            let half = (c[0][0] - c[1][1]) / 2.0;
            ((c[0][0] + c[1][1]) / 2.0 + (half * half + c[0][1] * c[0][1]).sqrt()).sqrt()
        };
        let first = sigma(s.covariance_en_m2);
        let jack = sigma(s.jackknife_covariance_en_m2.unwrap());
        assert!(err > 2.45 * first, "error {err} m, first-order σ {first} m");
        assert!(err < 2.45 * jack, "error {err} m, jackknife σ {jack} m");
        // Without the shared error the two agree in size.
        let clean = scene(&cam, &truth, 240, 1.0, 0.0, 11);
        let PnpOutcome::Solved(c) = solve_planar_pnp(&clean.corr, &cam, &params_for(&cam)).unwrap()
        else {
            panic!("clean scene not solved")
        };
        let ratio = sigma(c.jackknife_covariance_en_m2.unwrap()) / sigma(c.covariance_en_m2);
        assert!((0.3..3.0).contains(&ratio), "jackknife / first-order σ {ratio}");
    }

    #[test]
    fn covariance_matches_the_spread_over_noise_draws() {
        let cam = cam1000();
        let truth = look_pose(60.0, 25.0, [0.0, 0.0, 40.0]);
        let draws = 80;
        let mut errs = Vec::new();
        let mut predicted = [[0.0; 2]; 2];
        for seed in 0..draws {
            let s = scene(&cam, &truth, 60, 2.0, 0.0, 1000 + seed);
            let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
            let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
            let c = truth.centre();
            errs.push([sol.centre_m[0] - c[0], sol.centre_m[1] - c[1]]);
            for a in 0..2 {
                for b in 0..2 {
                    predicted[a][b] += sol.covariance_en_m2[a][b] / draws as f64;
                }
            }
        }
        let mut observed = [[0.0; 2]; 2];
        for e in &errs {
            for a in 0..2 {
                for b in 0..2 {
                    observed[a][b] += e[a] * e[b] / draws as f64;
                }
            }
        }
        let ratio = (observed[0][0] + observed[1][1]) / (predicted[0][0] + predicted[1][1]);
        assert!((0.6..1.6).contains(&ratio), "observed {observed:?} predicted {predicted:?}");
        for a in 0..2 {
            let r = observed[a][a] / predicted[a][a];
            assert!((0.5..2.0).contains(&r), "axis {a}: {r}");
        }
    }
}

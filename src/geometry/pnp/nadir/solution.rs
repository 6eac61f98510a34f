//! The pose, covariances and trust checks of a fitted nadir similarity.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in `pnp`: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Matrix4, Vector4};

use crate::geometry::pnp::{
    inlier_quality_check, jackknife_covariance, leave_one_cell_out, PnpParams, PnpRejection,
    PnpSolution, Pose,
};

use super::similarity::{fit, Problem, Similarity, C64};

/// The pose, centre and covariance of similarity `s` fitted on `inliers`.
pub(super) fn solution(
    problem: &Problem,
    s: &Similarity,
    inliers: &[usize],
    iterations: u32,
) -> Option<PnpSolution> {
    let h = s.height_m();
    let psi = s.heading_deg().to_radians();
    let c = C64 { re: -s.beta.re, im: -s.beta.im }.div(s.alpha)?;
    let centre = [c.re + problem.origin[0], c.im + problem.origin[1], h + problem.origin[2]];
    let (cp, sp) = (libm::cos(psi), libm::sin(psi));
    let rotation = Matrix3::new(cp, -sp, 0.0, -sp, -cp, 0.0, 0.0, 0.0, -1.0);
    let pose = Pose::from_centre(rotation, centre);

    // Normal matrix of the linear model u = α g + β in (α_re, α_im, β_re, β_im).
    let mut ata = Matrix4::<f64>::zeros();
    let mut ssr_norm = 0.0;
    let mut ssr_px = 0.0;
    for &i in inliers {
        let g = problem.ground[i];
        let rows = [Vector4::new(g.re, -g.im, 1.0, 0.0), Vector4::new(g.im, g.re, 0.0, 1.0)];
        for r in rows {
            ata += r * r.transpose();
        }
        let r = problem.image[i].sub(s.alpha.mul(g).add(s.beta));
        ssr_norm += r.norm2();
        ssr_px += problem.error2(s, i);
    }
    let n = inliers.len();
    let dof = (2 * n).saturating_sub(4).max(1) as f64;
    let cov = ata.try_inverse()? * (ssr_norm / dof);
    // C = −β/α: dC/dβ = −1/α, dC/dα = β/α² (complex derivatives as 2×2 real blocks).
    let inv_a = C64 { re: 1.0, im: 0.0 }.div(s.alpha)?;
    let d_beta = C64 { re: -inv_a.re, im: -inv_a.im };
    let d_alpha = s.beta.mul(inv_a).mul(inv_a);
    let block = |z: C64| [[z.re, -z.im], [z.im, z.re]];
    let (ja, jb) = (block(d_alpha), block(d_beta));
    let j = nalgebra::Matrix2x4::new(
        ja[0][0], ja[0][1], jb[0][0], jb[0][1], ja[1][0], ja[1][1], jb[1][0], jb[1][1],
    );
    let cen = j * cov * j.transpose();
    let centres: Vec<[f64; 2]> = leave_one_cell_out(inliers, |i| problem.px[i], problem.camera)
        .iter()
        .filter_map(|subset| fit(problem, subset))
        .filter_map(|t| C64 { re: -t.beta.re, im: -t.beta.im }.div(t.alpha))
        .map(|c| [c.re, c.im])
        .collect();
    Some(PnpSolution {
        heading_deg: pose.heading_deg(),
        tilt_deg: 0.0,
        pose,
        centre_m: centre,
        inliers: inliers.to_vec(),
        rmse_px: (ssr_px / n.max(1) as f64).sqrt(),
        covariance_en_m2: [[cen[(0, 0)], cen[(0, 1)]], [cen[(1, 0)], cen[(1, 1)]]],
        jackknife_covariance_en_m2: jackknife_covariance(&centres),
        iterations,
    })
}

pub(super) fn trust_check(
    problem: &Problem,
    solution: &PnpSolution,
    params: &PnpParams,
    needed: usize,
) -> Option<PnpRejection> {
    let got = solution.inliers.len();
    if got < needed {
        return Some(PnpRejection::TooFewInliers { needed, got });
    }
    let en: Vec<[f64; 2]> =
        solution.inliers.iter().map(|&i| [problem.ground[i].re, problem.ground[i].im]).collect();
    let px: Vec<[f64; 2]> = solution.inliers.iter().map(|&i| problem.px[i]).collect();
    inlier_quality_check(&en, &px, problem.camera, solution, params, true)
}

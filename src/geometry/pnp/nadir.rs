//! Planar PnP for a camera known to look straight down: 4 DoF instead of 6.
//!
//! Gimbal-stabilized UAV cameras record their attitude (DJI XMP
//! `GimbalPitchDegree` −90 = nadir). For such a photo of nearly flat ground
//! the general 6-DoF planar PnP ([`crate::geometry::pnp::solve_planar_pnp`]) is poorly
//! conditioned: a small tilt and a horizontal shift of the camera move the
//! image almost alike, so with the coarse keypoints of a 0.5 m/px reference
//! the tilt absorbs noise and the centre moves by `height · tan(tilt)`
//! (measured on the Brighton photos: tilts of 5–46° for a nadir gimbal,
//! errors growing as 40 m · tan(tilt), 5–41 m). Knowing the vertical removes
//! that ambiguity — the "known vertical direction" absolute-pose problem
//! (Kukelova, Bujnak & Pajdla, ACCV 2010), here in its planar, zero-tilt form.
//!
//! # Model
//!
//! Frames as in [`crate::geometry::pnp`]. A nadir camera with heading ψ (azimuth of
//! image-up, clockwise from north) has rows x = (cos ψ, −sin ψ, 0),
//! y = (−sin ψ, −cos ψ, 0), z = (0, 0, −1) in world axes. A ground point
//! `g = (E, N)` at height `z₀` seen from `C = (Cₑ, Cₙ, z₀ + H)` has normalized
//! image coordinates `(xₙ, yₙ)` with
//!
//! `u = xₙ − i·yₙ = α·g + β`, `α = e^{iψ} / H`, `β = −α·C`
//!
//! in complex numbers: a 2-D similarity, linear in `α, β`. Its residuals are
//! exactly the normalized reprojection errors, so least squares on `α, β` is
//! the maximum-likelihood pose under pixel noise (for `fx = fy`).
//!
//! # Method
//!
//! RANSAC over 2-point samples ([`SplitMix64`], the caller's seed; an inlier
//! has reprojection error ≤ `threshold_px`) — every pair, in order, when
//! there are no more pairs than `max_iterations` (up to about 100 pooled
//! pairs at the default budget: the best consensus of all, whatever the
//! pairs' order), else the sample budget as in [`crate::geometry::pnp`]
//! ([`crate::geometry::pnp::DEFAULT_MIN_ITERATIONS`]) — least squares on the inliers,
//! inliers recomputed and refitted while they change (at most
//! [`crate::geometry::pnp::MAX_INLIER_REFINEMENTS`] times). Covariance of `(Cₑ, Cₙ)`
//! by first-order propagation of `σ²(AᵀA)⁻¹` through `C = −β/α`, with
//! `σ² = SSR / (2n − 4)`. The trust checks are those of the general solver
//! that apply: inlier count, collinear or tiny inlier sets, RMSE, position
//! uncertainty.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in `pnp`: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Matrix4, Vector4};

use crate::geometry::pnp::{
    inlier_quality_check, jackknife_covariance, leave_one_cell_out, ransac_iterations_needed,
    Correspondence, PnpOutcome, PnpParams, PnpRejection, PnpSolution, Pose, MAX_CORRESPONDENCES,
    MAX_INLIER_REFINEMENTS,
};
use crate::imagery::camera::Camera;
use crate::rng::SplitMix64;
use crate::{Error, Result};

/// What the photo's metadata says about the pose, used to restrict the
/// nadir solver's RANSAC hypotheses. Recorded attitude and altitude then
/// steer the search instead of only vetoing its winner: a consensus that
/// contradicts them (often a handful of chance inliers) cannot hide a
/// consistent one with fewer inliers, and is never the answer.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NadirPrior {
    /// `[lowest, highest]` camera height above the points' plane, metres.
    pub height_range_m: Option<[f64; 2]>,
    /// Heading axis `(axis_deg, tolerance_deg)`: the heading
    /// ([`crate::geometry::pnp::Pose::heading_deg`]) must lie within `tolerance_deg`
    /// of `axis_deg` or of `axis_deg + 180°` (DJI yaw tags are sometimes
    /// 180° off).
    pub heading_axis_deg: Option<(f64, f64)>,
}

impl NadirPrior {
    fn check(&self) -> Result<()> {
        if let Some([lo, hi]) = self.height_range_m {
            if !(lo >= 0.0 && lo <= hi && hi.is_finite()) {
                return Err(Error::bad_input(
                    "PnP height range",
                    format!("[{lo}, {hi}] m must be finite with 0 ≤ lowest ≤ highest"),
                ));
            }
        }
        if let Some((axis, tol)) = self.heading_axis_deg {
            if !(axis.is_finite() && (0.0..=90.0).contains(&tol)) {
                return Err(Error::bad_input(
                    "PnP heading prior",
                    format!("axis {axis}° must be finite and tolerance {tol}° within [0, 90]"),
                ));
            }
        }
        Ok(())
    }

    /// Whether a camera `height_m` above the plane with `heading_deg` agrees.
    pub fn admits(&self, height_m: f64, heading_deg: f64) -> bool {
        let height_ok = self.height_range_m.is_none_or(|[lo, hi]| (lo..=hi).contains(&height_m));
        let heading_ok = self
            .heading_axis_deg
            .is_none_or(|(axis, tol)| axis_difference_deg(heading_deg, axis) <= tol);
        height_ok && heading_ok
    }
}

/// Smallest angle in degrees between direction `a` and the axis through
/// `b` (both `b` and `b + 180°`), in `[0, 90]`.
pub fn axis_difference_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(180.0);
    d.min(180.0 - d)
}

/// Correspondences in a minimal sample of the nadir solver.
pub const NADIR_SAMPLE_SIZE: usize = 2;

/// Smallest distance in metres between the two ground points of a sample.
const MIN_SAMPLE_SEPARATION_M: f64 = 1e-3;

/// A complex number `re + i·im`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct C64 {
    re: f64,
    im: f64,
}

impl C64 {
    fn mul(self, o: C64) -> C64 {
        C64 { re: self.re * o.re - self.im * o.im, im: self.re * o.im + self.im * o.re }
    }
    fn sub(self, o: C64) -> C64 {
        C64 { re: self.re - o.re, im: self.im - o.im }
    }
    fn add(self, o: C64) -> C64 {
        C64 { re: self.re + o.re, im: self.im + o.im }
    }
    fn norm2(self) -> f64 {
        self.re * self.re + self.im * self.im
    }
    /// `self / o`, `None` when `o` is 0.
    fn div(self, o: C64) -> Option<C64> {
        let d = o.norm2();
        (d > 0.0).then(|| C64 {
            re: (self.re * o.re + self.im * o.im) / d,
            im: (self.im * o.re - self.re * o.im) / d,
        })
    }
}

/// The similarity `u = α·g + β` (ground metres, relative to the points' mean,
/// → normalized image coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Similarity {
    alpha: C64,
    beta: C64,
}

impl Similarity {
    /// Camera height above the points' plane, metres: `1 / |α|`.
    fn height_m(&self) -> f64 {
        1.0 / self.alpha.norm2().sqrt()
    }

    /// Heading ψ = arg α in degrees, as [`Pose::heading_deg`] of the pose.
    fn heading_deg(&self) -> f64 {
        libm::atan2(self.alpha.im, self.alpha.re).to_degrees()
    }
}

struct Problem<'a> {
    camera: &'a Camera,
    /// Ground points minus their mean, metres.
    ground: Vec<C64>,
    /// `xₙ − i·yₙ` of each image point.
    image: Vec<C64>,
    /// Pixels, for the spread check.
    px: Vec<[f64; 2]>,
    origin: [f64; 3],
}

impl Problem<'_> {
    /// Squared pixel error of correspondence `i` under `s`.
    fn error2(&self, s: &Similarity, i: usize) -> f64 {
        let (Some(g), Some(u)) = (self.ground.get(i), self.image.get(i)) else {
            return f64::INFINITY;
        };
        let r = u.sub(s.alpha.mul(*g).add(s.beta));
        let (ex, ey) = (r.re * self.camera.fx, r.im * self.camera.fy);
        ex * ex + ey * ey
    }

    fn inliers(&self, s: &Similarity, thr2: f64) -> Vec<usize> {
        (0..self.ground.len()).filter(|&i| self.error2(s, i) <= thr2).collect()
    }
}

/// Least-squares similarity on `idx` (≥ 2 distinct ground points).
fn fit(problem: &Problem, idx: &[usize]) -> Option<Similarity> {
    let n = idx.len() as f64;
    if idx.len() < NADIR_SAMPLE_SIZE {
        return None;
    }
    let mean = |v: &[C64]| {
        let (re, im) = idx.iter().fold((0.0, 0.0), |(a, b), &i| (a + v[i].re, b + v[i].im));
        C64 { re: re / n, im: im / n }
    };
    let (gm, um) = (mean(&problem.ground), mean(&problem.image));
    // α = Σ conj(g − ḡ)(u − ū) / Σ |g − ḡ|².
    let (mut num, mut den) = (C64 { re: 0.0, im: 0.0 }, 0.0);
    for &i in idx {
        let g = problem.ground[i].sub(gm);
        let u = problem.image[i].sub(um);
        num = num.add(C64 { re: g.re, im: -g.im }.mul(u));
        den += g.norm2();
    }
    if !(den > MIN_SAMPLE_SEPARATION_M * MIN_SAMPLE_SEPARATION_M) {
        return None;
    }
    let alpha = C64 { re: num.re / den, im: num.im / den };
    if !(alpha.norm2() > 0.0) {
        return None;
    }
    Some(Similarity { alpha, beta: um.sub(alpha.mul(gm)) })
}

/// Solves the pose of a nadir camera from 2-D ↔ ground correspondences.
///
/// Same contract as [`crate::geometry::pnp::solve_planar_pnp`] (frames, pixel
/// convention, thresholds in pixels of `camera`, `Err` only for invalid
/// input, weak evidence as [`PnpOutcome::Untrusted`]); the solution's tilt is
/// 0 by assumption, `lm_max_iterations` is not used, and the world points
/// must lie on a horizontal plane (their mean height is the plane's).
///
/// RANSAC samples whose similarity contradicts `prior` are not scored
/// ([`NadirPrior`]); the final least-squares pose is not clamped to it.
pub fn solve_nadir_pnp(
    correspondences: &[Correspondence],
    camera: &Camera,
    params: &PnpParams,
    prior: &NadirPrior,
) -> Result<PnpOutcome> {
    camera.validate()?;
    params.validate()?;
    let untrusted = |rejection| Ok(PnpOutcome::Untrusted { rejection, best: None });
    if correspondences.len() > MAX_CORRESPONDENCES {
        return Err(Error::limit(
            "PnP correspondences",
            MAX_CORRESPONDENCES as u64,
            correspondences.len() as u64,
        ));
    }
    if !(params.threshold_px > 0.0 && params.threshold_px.is_finite() && params.max_rmse_px > 0.0) {
        return Err(Error::bad_input("PnP parameters", "thresholds must be positive and finite"));
    }
    prior.check()?;
    let needed = params.min_inliers.max(NADIR_SAMPLE_SIZE + 1);
    let n = correspondences.len();
    if n < needed {
        return untrusted(PnpRejection::TooFewCorrespondences { needed, got: n });
    }
    let problem = prepare(correspondences, camera)?;

    let thr2 = params.threshold_px * params.threshold_px;
    let mut rng = SplitMix64::new(params.seed);
    let mut best: Option<(Vec<usize>, f64)> = None;
    let max_iter = params.max_iterations.max(1);
    let mut iterations = 0u32;
    let mut out_of_range = 0u32; // samples the prior rejected
    let mut needed_iter = u64::from(max_iter);
    // Every pair, in order, when they fit in the budget: no sampling at all.
    let all_pairs = n.saturating_mul(n - 1) / 2;
    let exhaustive = all_pairs <= max_iter as usize;
    let (mut next_i, mut next_j) = (0usize, 1usize);
    // Samples outside the height range do not count towards the adaptive
    // stopping rule (it assumes every sample is scored); `max_iterations`
    // still bounds all samples drawn.
    while iterations < max_iter
        && if exhaustive {
            next_i + 1 < n
        } else {
            u64::from(iterations - out_of_range) < needed_iter
        }
    {
        iterations += 1;
        let mut sample = [0usize; NADIR_SAMPLE_SIZE];
        if exhaustive {
            sample = [next_i, next_j];
            next_j += 1;
            if next_j == n {
                next_i += 1;
                next_j = next_i + 1;
            }
        } else if !rng.distinct_indices(n, &mut sample) {
            continue;
        }
        let Some(s) = fit(&problem, &sample) else { continue };
        if !prior.admits(s.height_m(), s.heading_deg()) {
            out_of_range += 1;
            continue;
        }
        let inl = problem.inliers(&s, thr2);
        let cost: f64 = inl.iter().map(|&i| problem.error2(&s, i)).sum();
        let better = match &best {
            None => true,
            Some((bi, bc)) => inl.len() > bi.len() || (inl.len() == bi.len() && cost < *bc),
        };
        if better {
            let ratio = inl.len() as f64 / n as f64;
            needed_iter = needed_iter.min(
                ransac_iterations_needed(
                    params.confidence,
                    ratio,
                    NADIR_SAMPLE_SIZE,
                    u64::from(max_iter),
                )
                .max(u64::from(params.min_iterations)),
            );
            best = Some((inl, cost));
        }
    }
    let Some((mut inliers, _)) = best else {
        if out_of_range > 0 {
            return untrusted(PnpRejection::NoHypothesisFitsPrior);
        }
        return untrusted(PnpRejection::Degenerate {
            reason: "no sample had two distinct ground points".into(),
        });
    };
    let mut s = match fit(&problem, &inliers) {
        Some(s) => s,
        None => {
            return untrusted(PnpRejection::TooFewInliers { needed, got: inliers.len() });
        }
    };
    for _ in 0..MAX_INLIER_REFINEMENTS {
        let next = problem.inliers(&s, thr2);
        if next == inliers {
            break;
        }
        match fit(&problem, &next) {
            Some(t) => {
                s = t;
                inliers = next;
            }
            None => break,
        }
    }
    let inliers = problem.inliers(&s, thr2);
    let Some(solution) = solution(&problem, &s, &inliers, iterations) else {
        return untrusted(PnpRejection::Degenerate {
            reason: "the normal matrix of the fit is singular".into(),
        });
    };
    let rejection = trust_check(&problem, &solution, params, needed);
    Ok(match rejection {
        None => PnpOutcome::Solved(solution),
        Some(rejection) => PnpOutcome::Untrusted { rejection, best: Some(solution) },
    })
}

fn prepare<'a>(correspondences: &[Correspondence], camera: &'a Camera) -> Result<Problem<'a>> {
    let n = correspondences.len() as f64;
    let mut origin = [0.0f64; 3];
    for (i, c) in correspondences.iter().enumerate() {
        if !c.image_px.iter().chain(c.world_m.iter()).all(|v| v.is_finite()) {
            return Err(Error::bad_input(
                format!("PnP correspondence {i}"),
                "has a non-finite coordinate",
            ));
        }
        for (o, w) in origin.iter_mut().zip(c.world_m) {
            *o += w / n;
        }
    }
    let mut p = Problem {
        camera,
        ground: Vec::with_capacity(correspondences.len()),
        image: Vec::with_capacity(correspondences.len()),
        px: Vec::with_capacity(correspondences.len()),
        origin,
    };
    for c in correspondences {
        p.ground.push(C64 { re: c.world_m[0] - origin[0], im: c.world_m[1] - origin[1] });
        let [xn, yn] = camera.normalize(c.image_px);
        p.image.push(C64 { re: xn, im: -yn });
        p.px.push(c.image_px);
    }
    Ok(p)
}

/// The pose, centre and covariance of similarity `s` fitted on `inliers`.
fn solution(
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

fn trust_check(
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A nadir camera `h` metres above `(e, n)` with heading `psi_deg`, and
    /// the correspondences of a grid of ground points it sees.
    fn scene(e: f64, n: f64, h: f64, psi_deg: f64) -> (Camera, Pose, Vec<Correspondence>) {
        let camera = Camera::from_hfov(1000, 750, 70.0).unwrap();
        let psi = psi_deg.to_radians();
        let (c, s) = (psi.cos(), psi.sin());
        let r = Matrix3::new(c, -s, 0.0, -s, -c, 0.0, 0.0, 0.0, -1.0);
        let pose = Pose::from_centre(r, [e, n, h]);
        let mut out = Vec::new();
        for i in 0..12 {
            for j in 0..9 {
                let w = [e - 30.0 + 5.0 * i as f64, n - 22.0 + 5.0 * j as f64, 0.0];
                if let Some(px) = pose.project(&camera, w) {
                    if px[0] >= 0.0 && px[1] >= 0.0 && px[0] < 1000.0 && px[1] < 750.0 {
                        out.push(Correspondence { image_px: px, world_m: w });
                    }
                }
            }
        }
        (camera, pose, out)
    }

    #[test]
    fn recovers_an_exact_nadir_pose_with_outliers() {
        for psi in [0.0, 37.0, 135.0, 300.0] {
            let (camera, truth, mut pts) = scene(12.0, -7.0, 45.0, psi);
            let n = pts.len();
            for k in (0..n).step_by(4) {
                pts[k].world_m[0] += 17.0 + k as f64;
            }
            let out = solve_nadir_pnp(&pts, &camera, &PnpParams::default(), &NadirPrior::default())
                .unwrap();
            let PnpOutcome::Solved(s) = out else { panic!("psi {psi}: {out:?}") };
            let want = truth.centre();
            for k in 0..3 {
                assert!(
                    (s.centre_m[k] - want[k]).abs() < 1e-6,
                    "psi {psi}: {:?} vs {want:?}",
                    s.centre_m
                );
            }
            let dh = (s.heading_deg - psi + 540.0) % 360.0 - 180.0;
            assert!(dh.abs() < 1e-6, "heading {} vs {psi}", s.heading_deg);
            assert!((s.rotation_matches(&truth)) < 1e-9);
            assert_eq!(s.inliers.len(), n - n.div_ceil(4));
            assert!(s.rmse_px < 1e-6 && s.position_std_m() < 1e-6);
        }
    }

    #[test]
    fn few_pairs_are_searched_exhaustively_and_many_by_the_whole_budget() {
        let (camera, _, mut pts) = scene(12.0, -7.0, 45.0, 37.0);
        pts.truncate(60);
        for k in (0..pts.len()).step_by(3) {
            pts[k].image_px[0] += 40.0 + k as f64;
        }
        let params = PnpParams::default();
        let solve = |pts: &[Correspondence], p: &PnpParams| match solve_nadir_pnp(
            pts,
            &camera,
            p,
            &NadirPrior::default(),
        )
        .unwrap()
        {
            PnpOutcome::Solved(s) => s,
            other => panic!("{other:?}"),
        };
        let s = solve(&pts, &params);
        assert_eq!(s.iterations as usize, 60 * 59 / 2, "every pair once");
        // Every pair is tried whatever their order: the same inliers and pose.
        let mut reversed = pts.clone();
        reversed.reverse();
        let r = solve(&reversed, &params);
        assert_eq!(r.inliers.len(), s.inliers.len());
        assert!((0..3).all(|k| (r.centre_m[k] - s.centre_m[k]).abs() < 1e-9));
        // More pairs than the budget: the whole budget, unless the adaptive stop is allowed.
        let few = PnpParams { max_iterations: 500, ..params };
        assert_eq!(solve(&pts, &few).iterations, 500);
        let adaptive = PnpParams { min_iterations: 0, ..few };
        assert!(solve(&pts, &adaptive).iterations < 100);
    }

    #[test]
    fn pixel_noise_gives_a_covariance_that_matches_the_scatter() {
        let (camera, truth, pts) = scene(0.0, 0.0, 40.0, 20.0);
        let mut rng = SplitMix64::new(5);
        let mut errs = Vec::new();
        let mut stds = Vec::new();
        for _ in 0..200 {
            let noisy: Vec<Correspondence> = pts
                .iter()
                .map(|c| {
                    let (u, v) = (rng.next_f64() - 0.5, rng.next_f64() - 0.5);
                    // Uniform noise of ±1.73 px has a 1 px standard deviation.
                    Correspondence {
                        image_px: [c.image_px[0] + 3.46 * u, c.image_px[1] + 3.46 * v],
                        ..*c
                    }
                })
                .collect();
            let out =
                solve_nadir_pnp(&noisy, &camera, &PnpParams::default(), &NadirPrior::default())
                    .unwrap();
            let PnpOutcome::Solved(s) = out else { panic!("{out:?}") };
            errs.push(s.centre_m[0] - truth.centre()[0]);
            stds.push(s.covariance_en_m2[0][0].sqrt());
        }
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
        let mean_std = stds.iter().sum::<f64>() / stds.len() as f64;
        assert!((rms / mean_std - 1.0).abs() < 0.3, "scatter {rms} m vs predicted σ {mean_std} m");
    }

    #[test]
    fn a_shared_error_in_part_of_the_photo_is_covered_by_the_jackknife_only() {
        // The ground under the left third of the photo registered 0.5 m off (a
        // misplaced tile), with 1 px noise: the pose moves, and only the region
        // jackknife's covariance is as large as that move.
        let (camera, truth, mut pts) = scene(0.0, 0.0, 40.0, 20.0);
        let mut rng = SplitMix64::new(9);
        for c in &mut pts {
            c.image_px[0] += 3.46 * (rng.next_f64() - 0.5);
            c.image_px[1] += 3.46 * (rng.next_f64() - 0.5);
            if c.image_px[0] < 333.0 {
                c.world_m[0] += 0.5;
            }
        }
        let out =
            solve_nadir_pnp(&pts, &camera, &PnpParams::default(), &NadirPrior::default()).unwrap();
        let PnpOutcome::Solved(s) = out else { panic!("{out:?}") };
        let err = (s.centre_m[0] - truth.centre()[0]).hypot(s.centre_m[1] - truth.centre()[1]);
        let sigma = |c: [[f64; 2]; 2]| (c[0][0] + c[1][1]).sqrt();
        let first = sigma(s.covariance_en_m2);
        let jack = sigma(s.jackknife_covariance_en_m2.unwrap());
        assert!(err > 2.45 * first, "error {err} m, first-order σ {first} m");
        assert!(err < 2.45 * jack, "error {err} m, jackknife σ {jack} m");
    }

    #[test]
    fn too_few_points_and_bad_input() {
        let (camera, _, pts) = scene(0.0, 0.0, 40.0, 0.0);
        let out =
            solve_nadir_pnp(&pts[..3], &camera, &PnpParams::default(), &NadirPrior::default())
                .unwrap();
        assert!(matches!(
            out,
            PnpOutcome::Untrusted { rejection: PnpRejection::TooFewCorrespondences { .. }, .. }
        ));
        let mut bad = pts.clone();
        bad[0].world_m[1] = f64::NAN;
        assert_eq!(
            solve_nadir_pnp(&bad, &camera, &PnpParams::default(), &NadirPrior::default())
                .unwrap_err()
                .kind(),
            crate::ErrorKind::BadInput
        );
        // All ground points in one spot: no sample has two distinct points.
        let same: Vec<Correspondence> =
            pts.iter().map(|c| Correspondence { world_m: [1.0, 2.0, 0.0], ..*c }).collect();
        let out =
            solve_nadir_pnp(&same, &camera, &PnpParams::default(), &NadirPrior::default()).unwrap();
        assert!(out.solved().is_none(), "{out:?}");
    }

    /// 15 correspondences of the true pose (40 m, heading 30°) mixed with
    /// the 30+ of another consistent pose `(h, psi)` over other ground.
    fn two_consensus(h: f64, psi: f64) -> (Camera, Pose, Vec<Correspondence>) {
        let (camera, truth, a) = scene(0.0, 0.0, 40.0, 30.0);
        let (_, _, b) = scene(300.0, 0.0, h, psi);
        assert!(b.len() >= 30);
        let mut pts: Vec<Correspondence> =
            a.iter().step_by(a.len() / 15).take(15).copied().collect();
        pts.extend(b);
        (camera, truth, pts)
    }

    #[test]
    fn the_prior_picks_the_consensus_that_agrees_with_it() {
        let params = PnpParams::default();
        for (h, psi, prior) in [
            (80.0, 30.0, NadirPrior { height_range_m: Some([26.0, 54.0]), heading_axis_deg: None }),
            (
                40.0,
                100.0,
                NadirPrior { height_range_m: None, heading_axis_deg: Some((210.0, 15.0)) },
            ),
        ] {
            let (camera, truth, pts) = two_consensus(h, psi);
            let without = solve_nadir_pnp(&pts, &camera, &params, &NadirPrior::default()).unwrap();
            let s = without.solved().expect("the larger consensus is a valid pose");
            assert!((s.centre_m[0] - 300.0).abs() < 1e-6 && (s.centre_m[2] - h).abs() < 1e-6);
            let with = solve_nadir_pnp(&pts, &camera, &params, &prior).unwrap();
            let s = with.solved().unwrap_or_else(|| panic!("{with:?}"));
            for k in 0..3 {
                assert!((s.centre_m[k] - truth.centre()[k]).abs() < 1e-6, "{:?}", s.centre_m);
            }
            assert_eq!(s.inliers.len(), 15);
        }
    }

    #[test]
    fn no_hypothesis_in_the_prior_and_bad_priors() {
        let (camera, _, pts) = scene(0.0, 0.0, 40.0, 30.0);
        let params = PnpParams::default();
        let far = NadirPrior { height_range_m: Some([100.0, 120.0]), heading_axis_deg: None };
        let out = solve_nadir_pnp(&pts, &camera, &params, &far).unwrap();
        assert!(
            matches!(
                out,
                PnpOutcome::Untrusted { rejection: PnpRejection::NoHypothesisFitsPrior, .. }
            ),
            "{out:?}"
        );
        for bad in [
            NadirPrior { height_range_m: Some([50.0, 40.0]), heading_axis_deg: None },
            NadirPrior { height_range_m: Some([-1.0, f64::INFINITY]), heading_axis_deg: None },
            NadirPrior { height_range_m: None, heading_axis_deg: Some((f64::NAN, 10.0)) },
            NadirPrior { height_range_m: None, heading_axis_deg: Some((0.0, 91.0)) },
        ] {
            let err = solve_nadir_pnp(&pts, &camera, &params, &bad).unwrap_err();
            assert_eq!(err.kind(), crate::ErrorKind::BadInput, "{bad:?}");
        }
    }

    #[test]
    fn axis_difference_folds_the_180_degree_flip() {
        assert_eq!(axis_difference_deg(40.0, 40.0), 0.0);
        assert!((axis_difference_deg(42.3, -140.0) - 2.3).abs() < 1e-9);
        assert!((axis_difference_deg(10.0, 350.0) - 20.0).abs() < 1e-9);
        assert!((axis_difference_deg(100.0, 10.0) - 90.0).abs() < 1e-9);
        assert!((axis_difference_deg(-170.0, 20.0) - 10.0).abs() < 1e-9);
        let p =
            NadirPrior { height_range_m: Some([30.0, 50.0]), heading_axis_deg: Some((45.0, 15.0)) };
        assert!(
            p.admits(40.0, 225.0 + 14.0) && !p.admits(40.0, 45.0 + 16.0) && !p.admits(51.0, 45.0)
        );
    }

    impl PnpSolution {
        fn rotation_matches(&self, truth: &Pose) -> f64 {
            (self.pose.rotation - truth.rotation).abs().max()
        }
    }
}

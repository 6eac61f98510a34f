//! The nadir camera as a complex 2-D similarity `u = α·g + β` and its
//! least-squares fit.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in `pnp`: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::imagery::camera::Camera;
use crate::{Error, Result};

use super::super::Correspondence;
use super::NADIR_SAMPLE_SIZE;

/// Smallest distance in metres between the two ground points of a sample.
pub(super) const MIN_SAMPLE_SEPARATION_M: f64 = 1e-3;

/// A complex number `re + i·im`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct C64 {
    pub(super) re: f64,
    pub(super) im: f64,
}

impl C64 {
    pub(super) fn mul(self, o: C64) -> C64 {
        C64 { re: self.re * o.re - self.im * o.im, im: self.re * o.im + self.im * o.re }
    }
    pub(super) fn sub(self, o: C64) -> C64 {
        C64 { re: self.re - o.re, im: self.im - o.im }
    }
    pub(super) fn add(self, o: C64) -> C64 {
        C64 { re: self.re + o.re, im: self.im + o.im }
    }
    pub(super) fn norm2(self) -> f64 {
        self.re * self.re + self.im * self.im
    }
    /// `self / o`, `None` when `o` is 0.
    pub(super) fn div(self, o: C64) -> Option<C64> {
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
pub(super) struct Similarity {
    pub(super) alpha: C64,
    pub(super) beta: C64,
}

impl Similarity {
    /// Camera height above the points' plane, metres: `1 / |α|`.
    pub(super) fn height_m(&self) -> f64 {
        1.0 / self.alpha.norm2().sqrt()
    }

    /// Heading ψ = arg α in degrees, as [`Pose::heading_deg`] of the pose.
    pub(super) fn heading_deg(&self) -> f64 {
        libm::atan2(self.alpha.im, self.alpha.re).to_degrees()
    }
}

pub(super) struct Problem<'a> {
    pub(super) camera: &'a Camera,
    /// Ground points minus their mean, metres.
    pub(super) ground: Vec<C64>,
    /// `xₙ − i·yₙ` of each image point.
    pub(super) image: Vec<C64>,
    /// Pixels, for the spread check.
    pub(super) px: Vec<[f64; 2]>,
    pub(super) origin: [f64; 3],
}

impl Problem<'_> {
    /// Squared pixel error of correspondence `i` under `s`.
    pub(super) fn error2(&self, s: &Similarity, i: usize) -> f64 {
        let (Some(g), Some(u)) = (self.ground.get(i), self.image.get(i)) else {
            return f64::INFINITY;
        };
        let r = u.sub(s.alpha.mul(*g).add(s.beta));
        let (ex, ey) = (r.re * self.camera.fx, r.im * self.camera.fy);
        ex * ex + ey * ey
    }

    pub(super) fn inliers(&self, s: &Similarity, thr2: f64) -> Vec<usize> {
        (0..self.ground.len()).filter(|&i| self.error2(s, i) <= thr2).collect()
    }
}

/// Least-squares similarity on `idx` (≥ 2 distinct ground points).
pub(super) fn fit(problem: &Problem, idx: &[usize]) -> Option<Similarity> {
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

/// Checks the input is finite and moves it to the ground frame around its mean.
pub(super) fn prepare<'a>(
    correspondences: &[Correspondence],
    camera: &'a Camera,
) -> Result<Problem<'a>> {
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

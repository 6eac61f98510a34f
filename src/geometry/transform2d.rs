//! 2-D transform models and their least-squares fits.
//!
//! A [`Transform2`] is a homogeneous 3×3 matrix that maps *source* pixels
//! `(x, y)` to *destination* pixels, both in the crate's pixel convention
//! (see the crate docs). Four models are supported, in increasing degrees of
//! freedom: [`TransformModel::Euclidean`] (rotation + translation, 3 DoF),
//! [`TransformModel::Similarity`] (+ uniform scale, 4), [`TransformModel::Affine`]
//! (6, the paper's choice, spec §5.3) and [`TransformModel::Projective`] (8).
//!
//! [`fit`] computes the least-squares estimate of a model from `n ≥ min_samples`
//! correspondences:
//!
//! * Euclidean / similarity: Umeyama (1991), in its 2-D closed form — it
//!   minimizes `Σ ‖dst − (c·R·src + t)‖²` over proper rotations `R` (no
//!   reflection), with `c = 1` for the Euclidean model.
//! * Affine: linear least squares, `Σ ‖dst − (A·src + t)‖²`.
//! * Projective: Hartley-normalized direct linear transform (DLT). This
//!   minimizes the *algebraic* error of the normalized points, not the
//!   geometric reprojection error (no nonlinear refinement).
//!
//! Degenerate configurations return [`Error::BadInput`] instead of a matrix
//! with NaNs, so RANSAC can skip such samples.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Matrix2, Matrix3, SMatrix};

use crate::error::{Error, Result};
use crate::geometry::linalg::{centred_moments as moments, Hartley};

/// Relative tolerance below which a point configuration counts as degenerate
/// (coincident points: spread / mean square magnitude; collinear points:
/// scatter determinant / squared scatter trace). Dimensionless.
pub const DEGENERACY_REL_TOL: f64 = 1e-12;

/// Homogeneous denominators `w` with `|w|` at most this are treated as points
/// mapped to infinity by [`Transform2::apply`]. Dimensionless (the matrix is
/// scaled so that its bottom-right entry is 1 whenever that entry is not tiny).
pub const MIN_HOMOGENEOUS_W: f64 = 1e-12;

/// The family a [`Transform2`] belongs to.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum TransformModel {
    /// Rotation and translation (3 DoF).
    Euclidean,
    /// Rotation, uniform scale and translation (4 DoF).
    Similarity,
    /// General linear map and translation (6 DoF); the paper's model (spec §5.3).
    #[default]
    Affine,
    /// Plane homography (8 DoF).
    Projective,
}

impl TransformModel {
    /// Every model, in increasing degrees of freedom.
    pub const ALL: [TransformModel; 4] = [
        TransformModel::Euclidean,
        TransformModel::Similarity,
        TransformModel::Affine,
        TransformModel::Projective,
    ];

    /// The number of correspondences a minimal sample has (2, 2, 3, 4).
    pub fn min_samples(self) -> usize {
        match self {
            TransformModel::Euclidean | TransformModel::Similarity => 2,
            TransformModel::Affine => 3,
            TransformModel::Projective => 4,
        }
    }

    /// Degrees of freedom (3, 4, 6, 8).
    pub fn dof(self) -> usize {
        match self {
            TransformModel::Euclidean => 3,
            TransformModel::Similarity => 4,
            TransformModel::Affine => 6,
            TransformModel::Projective => 8,
        }
    }

    /// The lowercase name used by serde, [`FromStr`] and [`fmt::Display`].
    pub fn name(self) -> &'static str {
        match self {
            TransformModel::Euclidean => "euclidean",
            TransformModel::Similarity => "similarity",
            TransformModel::Affine => "affine",
            TransformModel::Projective => "projective",
        }
    }
}

impl fmt::Display for TransformModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TransformModel {
    type Err = Error;

    /// Parses `euclidean`, `similarity`, `affine` or `projective` (ASCII case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        TransformModel::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| {
                Error::bad_input(
                    "transform model",
                    format!("{s:?} is not one of euclidean, similarity, affine, projective"),
                )
            })
    }
}

/// A 2-D transform: homogeneous 3×3 `matrix` mapping source pixels to
/// destination pixels, `[x', y', w']ᵀ = matrix · [x, y, 1]ᵀ`, `dst = (x'/w', y'/w')`.
///
/// For every model but [`TransformModel::Projective`] the bottom row is `[0, 0, 1]`.
/// Serializes as `{"model": "affine", "matrix": [m00, m01, m02, m10, …, m22]}`
/// (row-major).
#[derive(Clone, Debug, PartialEq)]
pub struct Transform2 {
    /// The family the matrix belongs to.
    pub model: TransformModel,
    /// The homogeneous matrix (source px → destination px).
    pub matrix: Matrix3<f64>,
}

impl Transform2 {
    /// The identity of `model`.
    pub fn identity(model: TransformModel) -> Self {
        Self { model, matrix: Matrix3::identity() }
    }

    /// Maps source pixel `p` to the destination; `None` when `p` maps to
    /// infinity (`|w| ≤ MIN_HOMOGENEOUS_W`) or to a non-finite point.
    pub fn apply(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        apply_matrix(&self.matrix, p)
    }

    /// Euclidean distance in destination pixels between `apply(src)` and `dst`;
    /// `+∞` when `apply` fails.
    pub fn residual(&self, src: [f64; 2], dst: [f64; 2]) -> f64 {
        match self.apply(src) {
            Some(q) => (sq(q[0] - dst[0]) + sq(q[1] - dst[1])).sqrt(),
            None => f64::INFINITY,
        }
    }

    /// The matrix in row-major order `[m00, m01, m02, m10, …, m22]`.
    pub fn to_row_major(&self) -> [f64; 9] {
        let m = &self.matrix;
        [
            m[(0, 0)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 0)],
            m[(1, 1)],
            m[(1, 2)],
            m[(2, 0)],
            m[(2, 1)],
            m[(2, 2)],
        ]
    }
}

impl serde::Serialize for Transform2 {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = serializer.serialize_struct("Transform2", 2)?;
        st.serialize_field("model", &self.model)?;
        st.serialize_field("matrix", &self.to_row_major())?;
        st.end()
    }
}

/// `value > bound`; false when either is NaN, so NaN fails every
/// "large enough" test (and counts as degenerate).
fn above(value: f64, bound: f64) -> bool {
    value > bound
}

/// `matrix · [x, y, 1]ᵀ`, dehomogenized; `None` when `w` is (near) zero or
/// the result is not finite.
pub(crate) fn apply_matrix(m: &Matrix3<f64>, p: [f64; 2]) -> Option<[f64; 2]> {
    let x = m[(0, 0)] * p[0] + m[(0, 1)] * p[1] + m[(0, 2)];
    let y = m[(1, 0)] * p[0] + m[(1, 1)] * p[1] + m[(1, 2)];
    let w = m[(2, 0)] * p[0] + m[(2, 1)] * p[1] + m[(2, 2)];
    if !above(w.abs(), MIN_HOMOGENEOUS_W) {
        return None;
    }
    let q = [x / w, y / w];
    (q[0].is_finite() && q[1].is_finite()).then_some(q)
}

/// The linear part of a 2-D transform, `[[a, b], [c, d]]` (the top-left 2×2
/// of its matrix), as its two singular values and the angle of its nearest
/// rotation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearPart {
    /// Smallest and largest singular value: the least and most a length is
    /// scaled, in any direction.
    pub scales: [f64; 2],
    /// Angle of the rotation of the polar decomposition, degrees in
    /// (−180, 180]; positive turns clockwise on screen (image y down), as
    /// `[[cos, −sin], [sin, cos]]` does.
    pub rotation_deg: f64,
    /// `ad − bc > 0`: no mirror.
    pub preserves_orientation: bool,
}

/// The [`LinearPart`] of `m` (any bottom row; only the top-left 2×2 is read).
pub fn linear_part(m: &Matrix3<f64>) -> LinearPart {
    let (a, b, c, d) = (m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
    let det = a * d - b * c;
    // Singular values of a 2×2: σ₁² + σ₂² = ‖M‖²_F and σ₁σ₂ = |det|.
    let frob2 = a * a + b * b + c * c + d * d;
    let disc = (frob2 * frob2 - 4.0 * det * det).max(0.0).sqrt();
    let big = ((frob2 + disc) / 2.0).max(0.0).sqrt();
    let small = if big > 0.0 { det.abs() / big } else { 0.0 };
    LinearPart {
        scales: [small, big],
        rotation_deg: libm::atan2(c - b, a + d).to_degrees(),
        preserves_orientation: det > 0.0,
    }
}

/// The least-squares transform of `model` mapping `src[i]` to `dst[i]`
/// (see the module docs for each model's estimator).
///
/// Errors: [`Error::BadInput`] when the lengths differ, a coordinate is not
/// finite, or the configuration is degenerate (coincident points for every
/// model; collinear source or destination points for affine and projective,
/// and for projective also any three collinear points of a minimal 4-point
/// sample); [`Error::TooFewMatches`] when `n < model.min_samples()`.
pub fn fit(model: TransformModel, src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Transform2> {
    if src.len() != dst.len() {
        return Err(Error::bad_input(
            "transform fit",
            format!("{} source points but {} destination points", src.len(), dst.len()),
        ));
    }
    let needed = model.min_samples();
    if src.len() < needed {
        return Err(Error::TooFewMatches { needed, got: src.len() });
    }
    if !src.iter().chain(dst).all(|p| p[0].is_finite() && p[1].is_finite()) {
        return Err(Error::bad_input("transform fit", "a point coordinate is not finite"));
    }
    let matrix = match model {
        TransformModel::Euclidean => fit_umeyama(src, dst, false)?,
        TransformModel::Similarity => fit_umeyama(src, dst, true)?,
        TransformModel::Affine => fit_affine(src, dst)?,
        TransformModel::Projective => fit_projective(src, dst)?,
    };
    if !matrix.iter().all(|v| v.is_finite()) {
        return Err(Error::bad_input("transform fit", "the fit is numerically degenerate"));
    }
    Ok(Transform2 { model, matrix })
}

/// `v²`, as a multiplication (no `powi`, for bit-identical wasm results).
fn sq(v: f64) -> f64 {
    v * v
}

fn degenerate(what: &str) -> Error {
    Error::bad_input("transform fit", format!("degenerate configuration: {what}"))
}

/// True when the points coincide numerically: spread ≤ tol · (spread + |mean|²).
fn coincident(mean: [f64; 2], second: [f64; 3]) -> bool {
    let spread = second[0] + second[2];
    let ms = spread + mean[0] * mean[0] + mean[1] * mean[1];
    !above(spread, DEGENERACY_REL_TOL * ms)
}

/// True when the points lie on one line numerically: det(scatter) ≤ tol · trace².
fn collinear(second: [f64; 3]) -> bool {
    let det = second[0] * second[2] - second[1] * second[1];
    let tr = second[0] + second[2];
    !above(det, DEGENERACY_REL_TOL * tr * tr)
}

fn fit_umeyama(src: &[[f64; 2]], dst: &[[f64; 2]], with_scale: bool) -> Result<Matrix3<f64>> {
    let (ms, ss) = moments(src);
    let (md, sd) = moments(dst);
    if coincident(ms, ss) {
        return Err(degenerate("source points coincide"));
    }
    if coincident(md, sd) {
        return Err(degenerate("destination points coincide"));
    }
    // C = Σ (d − μd)(s − μs)ᵀ / n; the best proper rotation maximizes
    // cosθ·(C00 + C11) + sinθ·(C10 − C01).
    let n = src.len() as f64;
    let (mut c00, mut c01, mut c10, mut c11) = (0.0, 0.0, 0.0, 0.0);
    for (s, d) in src.iter().zip(dst) {
        let (sx, sy) = (s[0] - ms[0], s[1] - ms[1]);
        let (dx, dy) = (d[0] - md[0], d[1] - md[1]);
        c00 += dx * sx;
        c01 += dx * sy;
        c10 += dy * sx;
        c11 += dy * sy;
    }
    let (a, b) = ((c00 + c11) / n, (c10 - c01) / n);
    let norm = (a * a + b * b).sqrt();
    let var_s = ss[0] + ss[2];
    let var_d = sd[0] + sd[2];
    if !above(norm, DEGENERACY_REL_TOL.sqrt() * (var_s * var_d).sqrt()) {
        return Err(degenerate("the rotation is undetermined"));
    }
    let (cos, sin) = (a / norm, b / norm);
    let scale = if with_scale { norm / var_s } else { 1.0 };
    let (r00, r01, r10, r11) = (scale * cos, -scale * sin, scale * sin, scale * cos);
    let tx = md[0] - (r00 * ms[0] + r01 * ms[1]);
    let ty = md[1] - (r10 * ms[0] + r11 * ms[1]);
    Ok(Matrix3::new(r00, r01, tx, r10, r11, ty, 0.0, 0.0, 1.0))
}

fn fit_affine(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Matrix3<f64>> {
    let (ms, ss) = moments(src);
    let (md, sd) = moments(dst);
    if coincident(ms, ss) || collinear(ss) {
        return Err(degenerate("source points are collinear"));
    }
    if coincident(md, sd) || collinear(sd) {
        return Err(degenerate("destination points are collinear"));
    }
    // Centred normal equations: A · S = B with S = Σ s̃ s̃ᵀ, B = Σ d̃ s̃ᵀ.
    let (mut b00, mut b01, mut b10, mut b11) = (0.0, 0.0, 0.0, 0.0);
    for (s, d) in src.iter().zip(dst) {
        let (sx, sy) = (s[0] - ms[0], s[1] - ms[1]);
        let (dx, dy) = (d[0] - md[0], d[1] - md[1]);
        b00 += dx * sx;
        b01 += dx * sy;
        b10 += dy * sx;
        b11 += dy * sy;
    }
    let n = src.len() as f64;
    let s = Matrix2::new(ss[0], ss[1], ss[1], ss[2]);
    let s_inv = s.try_inverse().ok_or_else(|| degenerate("source points are collinear"))?;
    let a = Matrix2::new(b00 / n, b01 / n, b10 / n, b11 / n) * s_inv;
    let tx = md[0] - (a[(0, 0)] * ms[0] + a[(0, 1)] * ms[1]);
    let ty = md[1] - (a[(1, 0)] * ms[0] + a[(1, 1)] * ms[1]);
    Ok(Matrix3::new(a[(0, 0)], a[(0, 1)], tx, a[(1, 0)], a[(1, 1)], ty, 0.0, 0.0, 1.0))
}

/// True when some three of the four points are (numerically) collinear: the
/// triangle's doubled area is tiny relative to its squared longest side.
fn any_three_collinear(p: &[[f64; 2]]) -> bool {
    const TRIPLES: [[usize; 3]; 4] = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]];
    TRIPLES.iter().any(|&[i, j, k]| match (p.get(i), p.get(j), p.get(k)) {
        (Some(a), Some(b), Some(c)) => {
            let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
            let (vx, vy) = (c[0] - a[0], c[1] - a[1]);
            let area2 = (ux * vy - uy * vx).abs();
            let l2 =
                (ux * ux + uy * uy).max(vx * vx + vy * vy).max(sq(c[0] - b[0]) + sq(c[1] - b[1]));
            !above(area2, DEGENERACY_REL_TOL.sqrt() * l2)
        }
        _ => true,
    })
}

/// Hartley's normalization matrix of `pts` ([`Hartley`]).
fn hartley(pts: &[[f64; 2]]) -> Result<Matrix3<f64>> {
    Hartley::of(pts).map(|h| h.matrix()).ok_or_else(|| degenerate("points coincide"))
}

fn fit_projective(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Matrix3<f64>> {
    let (_, ss) = moments(src);
    let (_, sd) = moments(dst);
    if collinear(ss) || collinear(sd) {
        return Err(degenerate("points are collinear"));
    }
    if src.len() == 4 && (any_three_collinear(src) || any_three_collinear(dst)) {
        return Err(degenerate("three points of a minimal sample are collinear"));
    }
    let ts = hartley(src)?;
    let td = hartley(dst)?;
    // Normal matrix AᵀA of the DLT system, two rows per correspondence:
    // [−x −y −1 0 0 0 ux uy u] and [0 0 0 −x −y −1 vx vy v].
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (s, d) in src.iter().zip(dst) {
        let (x, y) = (ts[(0, 0)] * s[0] + ts[(0, 2)], ts[(1, 1)] * s[1] + ts[(1, 2)]);
        let (u, v) = (td[(0, 0)] * d[0] + td[(0, 2)], td[(1, 1)] * d[1] + td[(1, 2)]);
        let r1 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r2 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for i in 0..9 {
            for j in i..9 {
                ata[(i, j)] += r1[i] * r1[j] + r2[i] * r2[j];
            }
        }
    }
    for i in 0..9 {
        for j in 0..i {
            ata[(i, j)] = ata[(j, i)];
        }
    }
    let svd = nalgebra::linalg::SVD::try_new_unordered(ata, false, true, f64::EPSILON, 0)
        .ok_or_else(|| Error::internal("projective fit", "SVD did not converge"))?;
    let v_t = svd.v_t.ok_or_else(|| Error::internal("projective fit", "SVD without V"))?;
    let sv = svd.singular_values;
    let mut order: [usize; 9] = [0, 1, 2, 3, 4, 5, 6, 7, 8];
    order.sort_by(|&a, &b| sv[a].total_cmp(&sv[b]));
    let (smallest, second, largest) = (sv[order[0]], sv[order[1]], sv[order[8]]);
    // The null space must be one-dimensional (σ are eigenvalues of AᵀA here).
    if !above(second, DEGENERACY_REL_TOL * largest) || !smallest.is_finite() {
        return Err(degenerate("the homography is not unique"));
    }
    let h = v_t.row(order[0]);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    // |det| of a unit-Frobenius-norm matrix is at most 3^(-3/2) ≈ 0.19.
    if !above(hn.determinant().abs(), DEGENERACY_REL_TOL.sqrt()) {
        return Err(degenerate("the homography is singular"));
    }
    let td_inv = td.try_inverse().ok_or_else(|| degenerate("points coincide"))?;
    let m = td_inv * hn * ts;
    let scale = if m[(2, 2)].abs() > MIN_HOMOGENEOUS_W * m.norm() { m[(2, 2)] } else { m.norm() };
    Ok(m / scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_part_of_known_matrices() {
        let close = |x: f64, y: f64| (x - y).abs() < 1e-12;
        // 2·R(30°) with a translation: both scales 2, angle 30°.
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let m = Matrix3::new(2.0 * c, -2.0 * s, 5.0, 2.0 * s, 2.0 * c, -3.0, 0.0, 0.0, 1.0);
        let l = linear_part(&m);
        assert!(close(l.scales[0], 2.0) && close(l.scales[1], 2.0), "{l:?}");
        assert!(close(l.rotation_deg, 30.0) && l.preserves_orientation);
        // R(−50°)·diag(3, 0.5): scales 0.5 and 3 whatever the rotation, angle −50°.
        let (c, s) = ((-50f64).to_radians().cos(), (-50f64).to_radians().sin());
        let m = Matrix3::new(3.0 * c, -0.5 * s, 0.0, 3.0 * s, 0.5 * c, 0.0, 0.0, 0.0, 1.0);
        let l = linear_part(&m);
        assert!(close(l.scales[0], 0.5) && close(l.scales[1], 3.0), "{l:?}");
        assert!(close(l.rotation_deg, -50.0), "{l:?}");
        // A mirror, and the zero map.
        assert!(
            !linear_part(&Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0))
                .preserves_orientation
        );
        let z = linear_part(&Matrix3::new(0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0));
        assert_eq!(z.scales, [0.0, 0.0]);
        assert!(!z.preserves_orientation);
        // A shear: singular values from the eigenvalues of MᵀM = [[1, 1], [1, 2]].
        let l = linear_part(&Matrix3::new(1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0));
        let (lo, hi) = ((3.0 - 5f64.sqrt()) / 2.0, (3.0 + 5f64.sqrt()) / 2.0);
        assert!(close(l.scales[0], lo.sqrt()) && close(l.scales[1], hi.sqrt()), "{l:?}");
    }

    use crate::rng::SplitMix64;

    fn gauss(r: &mut SplitMix64) -> f64 {
        // Box–Muller; tests only.
        let u = r.next_f64().max(1e-300);
        let v = r.next_f64();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    pub(crate) fn truth(model: TransformModel) -> Matrix3<f64> {
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        match model {
            TransformModel::Euclidean => Matrix3::new(c, -s, 40.0, s, c, -25.0, 0.0, 0.0, 1.0),
            TransformModel::Similarity => {
                let k = 1.3;
                Matrix3::new(k * c, -k * s, 40.0, k * s, k * c, -25.0, 0.0, 0.0, 1.0)
            }
            TransformModel::Affine => Matrix3::new(1.1, 0.2, 30.0, -0.15, 0.9, 12.0, 0.0, 0.0, 1.0),
            TransformModel::Projective => {
                Matrix3::new(1.05, 0.1, 20.0, -0.08, 0.95, 15.0, 2e-4, -1e-4, 1.0)
            }
        }
    }

    fn cloud(seed: u64, n: usize, m: &Matrix3<f64>, noise: f64) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
        let mut r = SplitMix64::new(seed);
        let src: Vec<[f64; 2]> =
            (0..n).map(|_| [r.next_f64() * 500.0, r.next_f64() * 500.0]).collect();
        let dst = src
            .iter()
            .map(|&p| {
                let q = apply_matrix(m, p).unwrap();
                [q[0] + noise * gauss(&mut r), q[1] + noise * gauss(&mut r)]
            })
            .collect();
        (src, dst)
    }

    fn max_corner_error(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        let mut e: f64 = 0.0;
        for p in [[0.0, 0.0], [500.0, 0.0], [0.0, 500.0], [500.0, 500.0], [250.0, 250.0]] {
            let (x, y) = (apply_matrix(a, p).unwrap(), apply_matrix(b, p).unwrap());
            e = e.max(((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2)).sqrt());
        }
        e
    }

    #[test]
    fn exact_data_is_recovered_for_every_model() {
        for model in TransformModel::ALL {
            let m = truth(model);
            let (src, dst) = cloud(1, 20, &m, 0.0);
            let t = fit(model, &src, &dst).unwrap();
            assert!(max_corner_error(&t.matrix, &m) < 1e-8, "{model}: {}", t.matrix);
            assert_eq!(t.model, model);
        }
    }

    #[test]
    fn minimal_samples_are_exact() {
        for model in
            [TransformModel::Similarity, TransformModel::Affine, TransformModel::Projective]
        {
            let m = truth(model);
            let (src, dst) = cloud(2, model.min_samples(), &m, 0.0);
            let t = fit(model, &src, &dst).unwrap();
            for (s, d) in src.iter().zip(&dst) {
                assert!(t.residual(*s, *d) < 1e-8, "{model}");
            }
        }
        let m = truth(TransformModel::Euclidean);
        let (src, dst) = cloud(2, 2, &m, 0.0);
        let t = fit(TransformModel::Euclidean, &src, &dst).unwrap();
        assert!(max_corner_error(&t.matrix, &m) < 1e-8);
    }

    #[test]
    fn noisy_fits_are_close_and_unbiased() {
        for model in TransformModel::ALL {
            let m = truth(model);
            let (src, dst) = cloud(3, 400, &m, 1.0);
            let t = fit(model, &src, &dst).unwrap();
            let e = max_corner_error(&t.matrix, &m);
            assert!(e < 1.0, "{model}: corner error {e}");
        }
    }

    #[test]
    fn euclidean_has_unit_scale_and_similarity_finds_it() {
        let m = truth(TransformModel::Similarity);
        let (src, dst) = cloud(4, 30, &m, 0.0);
        let e = fit(TransformModel::Euclidean, &src, &dst).unwrap();
        let det = e.matrix.fixed_view::<2, 2>(0, 0).determinant();
        assert!((det - 1.0).abs() < 1e-12);
        let s = fit(TransformModel::Similarity, &src, &dst).unwrap();
        let det = s.matrix.fixed_view::<2, 2>(0, 0).determinant();
        assert!((det - 1.69).abs() < 1e-9);
    }

    #[test]
    fn reflections_are_not_fitted_as_rotations() {
        // A mirrored cloud: the best proper rotation is not the mirror.
        let src = [[0.0, 0.0], [10.0, 0.0], [0.0, 5.0], [7.0, 3.0]];
        let dst: Vec<[f64; 2]> = src.iter().map(|p| [p[0], -p[1]]).collect();
        let t = fit(TransformModel::Similarity, &src, &dst).unwrap();
        assert!(t.matrix.fixed_view::<2, 2>(0, 0).determinant() > 0.0);
    }

    #[test]
    fn degenerate_configurations_are_errors() {
        let coincident = [[3.0, 4.0]; 5];
        let collinear: Vec<[f64; 2]> = (0..5).map(|i| [i as f64, 2.0 * i as f64 + 1.0]).collect();
        let good: Vec<[f64; 2]> =
            vec![[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0], [5.0, 3.0]];
        for model in TransformModel::ALL {
            let e = fit(model, &coincident, &good).unwrap_err();
            assert!(matches!(e, Error::BadInput { .. }), "{model}: {e}");
            let e = fit(model, &good, &coincident).unwrap_err();
            assert!(matches!(e, Error::BadInput { .. }), "{model}: {e}");
        }
        for model in [TransformModel::Affine, TransformModel::Projective] {
            assert!(
                matches!(fit(model, &collinear, &good), Err(Error::BadInput { .. })),
                "{model}"
            );
            assert!(
                matches!(fit(model, &good, &collinear), Err(Error::BadInput { .. })),
                "{model}"
            );
        }
        // Collinear points are fine for the Euclidean and similarity models.
        let shifted: Vec<[f64; 2]> = collinear.iter().map(|p| [p[0] + 1.0, p[1] - 2.0]).collect();
        for model in [TransformModel::Euclidean, TransformModel::Similarity] {
            let t = fit(model, &collinear, &shifted).unwrap();
            assert!(t.residual(collinear[3], shifted[3]) < 1e-9);
        }
        // Three of four collinear in a minimal projective sample.
        let src = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [0.0, 5.0]];
        let dst = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!(matches!(fit(TransformModel::Projective, &src, &dst), Err(Error::BadInput { .. })));
        // Collinear minimal affine sample.
        let src = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]];
        assert!(matches!(
            fit(TransformModel::Affine, &src, &dst[..3]),
            Err(Error::BadInput { .. })
        ));
    }

    #[test]
    fn bad_lengths_counts_and_values() {
        let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        assert!(matches!(fit(TransformModel::Affine, &p, &p[..2]), Err(Error::BadInput { .. })));
        assert_eq!(
            fit(TransformModel::Affine, &p[..2], &p[..2]).unwrap_err(),
            Error::TooFewMatches { needed: 3, got: 2 }
        );
        assert_eq!(
            fit(TransformModel::Projective, &p, &p).unwrap_err(),
            Error::TooFewMatches { needed: 4, got: 3 }
        );
        let nan = [[0.0, 0.0], [f64::NAN, 0.0], [0.0, 1.0]];
        assert!(matches!(fit(TransformModel::Affine, &nan, &p), Err(Error::BadInput { .. })));
    }

    #[test]
    fn apply_handles_points_at_infinity() {
        let t = Transform2 {
            model: TransformModel::Projective,
            matrix: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0),
        };
        assert_eq!(t.apply([0.0, 3.0]), None);
        assert_eq!(t.residual([0.0, 3.0], [0.0, 0.0]), f64::INFINITY);
        assert_eq!(t.apply([2.0, 4.0]), Some([1.0, 2.0]));
        assert_eq!(Transform2::identity(TransformModel::Affine).to_row_major()[4], 1.0);
    }

    #[test]
    fn model_names_round_trip() {
        for m in TransformModel::ALL {
            assert_eq!(m.to_string().parse::<TransformModel>().unwrap(), m);
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{m}\""));
        }
        assert_eq!("AFFINE".parse::<TransformModel>().unwrap(), TransformModel::Affine);
        assert!("homography".parse::<TransformModel>().is_err());
        assert_eq!(TransformModel::default(), TransformModel::Affine);
        assert_eq!(TransformModel::ALL.map(|m| m.min_samples()), [2, 2, 3, 4]);
    }
}

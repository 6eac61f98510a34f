//! Small dense linear algebra shared by the geometry solvers: point-set
//! moments and Hartley normalization, 2 × 2 and 9 × 9 symmetric eigen
//! problems, and the SO(3) exponential.
//!
//! Plain arithmetic, `sqrt` and `libm` only, so native and `wasm32` builds
//! give identical bits.

// Negated comparisons (`!(x > 0.0)`) are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Vector3};

/// Most cyclic sweeps of [`jacobi_min_eigenvector`].
const JACOBI_MAX_SWEEPS: usize = 64;

/// [`jacobi_min_eigenvector`] stops once the squared off-diagonal norm is at
/// most this fraction of the squared diagonal norm.
const JACOBI_OFF_DIAGONAL_TOLERANCE: f64 = 1e-32;

/// Above this |θ| the Jacobi rotation's tangent is taken as `1 / (2θ)`
/// (θ² would overflow).
const JACOBI_LARGE_THETA: f64 = 1e150;

/// Rotation angles (radians) below which [`exp_so3`] uses its first-order form.
const SO3_SMALL_ANGLE: f64 = 1e-12;

/// Centroid and centred second moments `(Σxx, Σxy, Σyy) / n` of `pts`
/// (NaN for an empty set).
pub(crate) fn centred_moments(pts: &[[f64; 2]]) -> ([f64; 2], [f64; 3]) {
    let n = pts.len() as f64;
    let (mut mx, mut my) = (0.0, 0.0);
    for p in pts {
        mx += p[0];
        my += p[1];
    }
    mx /= n;
    my /= n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    ([mx, my], [sxx / n, sxy / n, syy / n])
}

/// Principal standard deviations (major, minor) of a 2-D point set, in its
/// units; `(0, 0)` for an empty set.
pub(crate) fn principal_stds(p: &[[f64; 2]]) -> (f64, f64) {
    if p.is_empty() {
        return (0.0, 0.0);
    }
    let (_, [sxx, sxy, syy]) = centred_moments(p);
    let (l1, l2) = sym2_eigen(sxx, sxy, syy);
    (l1.max(0.0).sqrt(), l2.max(0.0).sqrt())
}

/// Eigenvalues (larger, smaller) of the symmetric matrix [[a, b], [b, d]].
pub(crate) fn sym2_eigen(a: f64, b: f64, d: f64) -> (f64, f64) {
    let mean = 0.5 * (a + d);
    let r = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (mean + r, mean - r)
}

/// Hartley's normalization of a 2-D point set (Hartley 1997): the similarity
/// `p ↦ scale · (p − mean)` that moves the centroid to the origin and makes
/// the mean distance from it √2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Hartley {
    /// `√2 / mean_distance`.
    pub scale: f64,
    /// Centroid of the points.
    pub mean: [f64; 2],
    /// Mean distance of the points from their centroid (> 0, may be `+∞`).
    pub mean_distance: f64,
}

impl Hartley {
    /// The normalization of `pts`, or `None` when they coincide (mean
    /// distance not positive, or NaN).
    pub fn of(pts: &[[f64; 2]]) -> Option<Hartley> {
        let (m, _) = centred_moments(pts);
        let mean_distance = pts
            .iter()
            .map(|p| {
                let (dx, dy) = (p[0] - m[0], p[1] - m[1]);
                (dx * dx + dy * dy).sqrt()
            })
            .sum::<f64>()
            / pts.len() as f64;
        if !(mean_distance > 0.0) {
            return None;
        }
        Some(Hartley { scale: std::f64::consts::SQRT_2 / mean_distance, mean: m, mean_distance })
    }

    /// The normalization as a homogeneous matrix, `[[s, 0, −s·mx], [0, s, −s·my], [0, 0, 1]]`.
    pub fn matrix(&self) -> Matrix3<f64> {
        let (k, m) = (self.scale, self.mean);
        Matrix3::new(k, 0.0, -k * m[0], 0.0, k, -k * m[1], 0.0, 0.0, 1.0)
    }

    /// The inverse normalization, `[[1/s, 0, mx], [0, 1/s, my], [0, 0, 1]]`.
    pub fn inverse_matrix(&self) -> Matrix3<f64> {
        let (k, m) = (self.scale, self.mean);
        Matrix3::new(1.0 / k, 0.0, m[0], 0.0, 1.0 / k, m[1], 0.0, 0.0, 1.0)
    }

    /// `scale · (p − mean)`.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [self.scale * (p[0] - self.mean[0]), self.scale * (p[1] - self.mean[1])]
    }
}

/// Eigenvector (unit norm) of the smallest eigenvalue of a symmetric 9 × 9
/// matrix, by cyclic Jacobi rotations (plain arithmetic and `sqrt`:
/// bit-reproducible).
pub(crate) fn jacobi_min_eigenvector(mut a: [[f64; 9]; 9]) -> [f64; 9] {
    let mut v = [[0.0f64; 9]; 9];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..JACOBI_MAX_SWEEPS {
        if !(off_diagonal_norm2(&a) > JACOBI_OFF_DIAGONAL_TOLERANCE * diagonal_norm2(&a)) {
            break;
        }
        for p in 0..9 {
            for q in p + 1..9 {
                jacobi_rotate(&mut a, &mut v, p, q);
            }
        }
    }
    let mut min = 0;
    for i in 1..9 {
        if a[i][i] < a[min][min] {
            min = i;
        }
    }
    v.map(|row| row[min])
}

/// Squared norm of the diagonal of `a`.
fn diagonal_norm2(a: &[[f64; 9]; 9]) -> f64 {
    let mut diag = 0.0;
    for (p, row) in a.iter().enumerate() {
        diag += row[p] * row[p];
    }
    diag
}

/// Squared norm of the strict upper triangle of `a`.
fn off_diagonal_norm2(a: &[[f64; 9]; 9]) -> f64 {
    let mut off = 0.0;
    for (p, row) in a.iter().enumerate() {
        for apq in &row[p + 1..] {
            off += apq * apq;
        }
    }
    off
}

/// One Jacobi rotation zeroing `a[p][q]`, accumulated into the eigenvectors `v`.
#[allow(clippy::needless_range_loop)]
fn jacobi_rotate(a: &mut [[f64; 9]; 9], v: &mut [[f64; 9]; 9], p: usize, q: usize) {
    let apq = a[p][q];
    if apq == 0.0 {
        return;
    }
    let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
    let t = if theta.abs() > JACOBI_LARGE_THETA {
        0.5 / theta
    } else {
        theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
    };
    let c = 1.0 / (t * t + 1.0).sqrt();
    let s = t * c;
    for row in a.iter_mut() {
        let (kp, kq) = (row[p], row[q]);
        row[p] = c * kp - s * kq;
        row[q] = s * kp + c * kq;
    }
    for k in 0..9 {
        let (pk, qk) = (a[p][k], a[q][k]);
        a[p][k] = c * pk - s * qk;
        a[q][k] = s * pk + c * qk;
    }
    for row in v.iter_mut() {
        let (kp, kq) = (row[p], row[q]);
        row[p] = c * kp - s * kq;
        row[q] = s * kp + c * kq;
    }
}

/// Rotation matrix of the rotation vector `w` (radians; Rodrigues), via `libm`.
pub(crate) fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta = w.norm();
    let k = Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0);
    if theta < SO3_SMALL_ANGLE {
        return Matrix3::identity() + k;
    }
    let (s, c) = (libm::sin(theta), libm::cos(theta));
    Matrix3::identity() + k * (s / theta) + k * k * ((1.0 - c) / (theta * theta))
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn jacobi_finds_the_null_vector() {
        let mut rng = SplitMix64::new(3);
        let rows: Vec<[f64; 9]> =
            (0..8).map(|_| std::array::from_fn(|_| rng.next_f64() - 0.5)).collect();
        // A random 8×9 system has a one-dimensional null space.
        let mut ata = [[0.0; 9]; 9];
        for r in &rows {
            for a in 0..9 {
                for b in 0..9 {
                    ata[a][b] += r[a] * r[b];
                }
            }
        }
        let h = jacobi_min_eigenvector(ata);
        let norm = h.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12);
        for r in &rows {
            let dot: f64 = r.iter().zip(&h).map(|(a, b)| a * b).sum();
            assert!(dot.abs() < 1e-10, "{dot}");
        }
    }

    #[test]
    fn hartley_normalizes_to_mean_distance_root_two() {
        let pts = [[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0]];
        let h = Hartley::of(&pts).unwrap();
        assert_eq!(h.mean, [2.0, 2.0]);
        let d: f64 = pts.iter().map(|&p| h.apply(p)).map(|q| q[0].hypot(q[1])).sum::<f64>() / 4.0;
        assert!((d - std::f64::consts::SQRT_2).abs() < 1e-12);
        assert!((h.inverse_matrix() * h.matrix() - Matrix3::identity()).norm() < 1e-12);
        assert_eq!(Hartley::of(&[[5.0, 5.0]; 3]), None);
        assert_eq!(Hartley::of(&[]), None);
    }

    #[test]
    fn small_eigen_problems() {
        assert_eq!(sym2_eigen(2.0, 0.0, 1.0), (2.0, 1.0));
        let (major, minor) = principal_stds(&[[-2.0, 0.0], [2.0, 0.0], [0.0, 1.0], [0.0, -1.0]]);
        assert!((major - 2f64.sqrt()).abs() < 1e-12 && (minor - 0.5f64.sqrt()).abs() < 1e-12);
        let r = exp_so3(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        assert!((r - Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)).norm() < 1e-12);
    }
}

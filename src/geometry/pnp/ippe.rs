//! The minimal solver: a normalized-DLT homography of the plane and both
//! poses of IPPE (Collins & Bartoli 2014, "Infinitesimal Plane-based Pose
//! Estimation", IJCV 109(3)).

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in the parent
// module: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Matrix3, Vector3};

use crate::geometry::linalg::{jacobi_min_eigenvector, Hartley};
use crate::imagery::camera::Camera;
use crate::Result;

use super::params::MIN_SAMPLE_SIZE;
use super::pose::Pose;
use super::problem::{prepare, LocalPose, Problem};
use super::Correspondence;

/// Planar camera pose for `correspondences` by a single homography over all
/// of them and IPPE, without RANSAC or refinement: both IPPE poses (world →
/// camera, caller's frame), the one with the smaller reprojection error
/// first. Empty when the geometry is degenerate or no pose has every point in
/// front of the camera.
///
/// World points are treated as lying on their mean height (see the module
/// docs); `Err` only for non-finite input or an invalid camera.
pub fn solve_planar_ippe(correspondences: &[Correspondence], camera: &Camera) -> Result<Vec<Pose>> {
    camera.validate()?;
    let problem = prepare(correspondences, camera)?;
    if problem.world.len() < MIN_SAMPLE_SIZE {
        return Ok(Vec::new());
    }
    let all: Vec<usize> = (0..problem.world.len()).collect();
    let mut poses: Vec<(f64, LocalPose)> = ippe_poses(&problem, &all)
        .into_iter()
        .flatten()
        .filter_map(|p| {
            let mut sse = 0.0;
            for &i in &all {
                sse += problem.sq_error(&p, i)?;
            }
            Some((sse, p))
        })
        .collect();
    poses.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(poses.iter().map(|(_, p)| problem.to_world_pose(p)).collect())
}

/// Both IPPE poses for the correspondences `idx` (≥ 4), in the local frame;
/// `None` entries when the homography or a pose cannot be formed.
pub(super) fn ippe_poses(problem: &Problem, idx: &[usize]) -> [Option<LocalPose>; 2] {
    let none = [None, None];
    if idx.len() < MIN_SAMPLE_SIZE {
        return none;
    }
    let mut m = Vector3::zeros();
    for &i in idx {
        m += problem.world[i];
    }
    m /= idx.len() as f64;
    let src: Vec<[f64; 2]> =
        idx.iter().map(|&i| [problem.world[i].x - m.x, problem.world[i].y - m.y]).collect();
    let dst: Vec<[f64; 2]> = idx.iter().map(|&i| problem.uv[i]).collect();
    let Some(h) = homography_dlt(&src, &dst) else { return none };
    if !(h[(2, 2)].abs() > 1e-12 * h.abs().max()) {
        return none;
    }
    let h = h / h[(2, 2)];
    let v = [h[(0, 2)], h[(1, 2)]];
    let j = [
        [h[(0, 0)] - h[(2, 0)] * h[(0, 2)], h[(0, 1)] - h[(2, 1)] * h[(0, 2)]],
        [h[(1, 0)] - h[(2, 0)] * h[(1, 2)], h[(1, 1)] - h[(2, 1)] * h[(1, 2)]],
    ];
    let Some((r1, r2)) = ippe_rotations(v, j) else { return none };
    let centred: Vec<Vector3<f64>> = idx.iter().map(|&i| problem.world[i] - m).collect();
    [r1, r2].map(|r| {
        let t = ippe_translation(&r, &centred, &dst)?;
        // x_cam = R (X − m) + t  ⇒  C = m − Rᵀ t.
        let pose = LocalPose::from_rt(r, t);
        let c = pose.c + m;
        c.iter().all(|v| v.is_finite()).then_some(LocalPose { r, c })
    })
}

/// Normalized-DLT homography `dst ~ H·src` (Hartley 1997) from ≥ 4 point
/// pairs, or `None` when either set collapses to a point (or spreads to
/// infinity).
pub(super) fn homography_dlt(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let finite = |h: &Hartley| h.mean_distance.is_finite();
    let hs = Hartley::of(src).filter(finite)?;
    let hd = Hartley::of(dst).filter(finite)?;
    let h = jacobi_min_eigenvector(dlt_normal_matrix(&hs, &hd, src, dst));
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    // H = Td⁻¹ · Ĥ · Ts with T(p) = s·(p − mean).
    let h = hd.inverse_matrix() * hn * hs.matrix();
    h.iter().all(|v| v.is_finite()).then_some(h)
}

/// Normal matrix `AᵀA` of the DLT system of the normalized pairs, two rows
/// per pair: `[−x −y −1 0 0 0 ux uy u]` and `[0 0 0 −x −y −1 vx vy v]`.
#[allow(clippy::needless_range_loop)]
fn dlt_normal_matrix(
    hs: &Hartley,
    hd: &Hartley,
    src: &[[f64; 2]],
    dst: &[[f64; 2]],
) -> [[f64; 9]; 9] {
    let mut ata = [[0.0f64; 9]; 9];
    for (s, d) in src.iter().zip(dst) {
        let [x, y] = hs.apply(*s);
        let [u, v] = hd.apply(*d);
        let r1 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r2 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for a in 0..9 {
            for b in a..9 {
                ata[a][b] += r1[a] * r1[b] + r2[a] * r2[b];
            }
        }
    }
    for a in 0..9 {
        for b in 0..a {
            ata[a][b] = ata[b][a];
        }
    }
    ata
}

/// IPPE's two rotations (Collins & Bartoli 2014, Algorithm 1) from the image
/// `v` of the plane origin (normalized coordinates) and the 2 × 2 Jacobian
/// `j` of the plane → image homography there.
pub(super) fn ippe_rotations(
    v: [f64; 2],
    j: [[f64; 2]; 2],
) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
    // Rv turns the camera's z axis onto the viewing ray (v, 1).
    let t = (v[0] * v[0] + v[1] * v[1]).sqrt();
    let rv = if t < 1e-14 {
        Matrix3::identity()
    } else {
        let s = (t * t + 1.0).sqrt();
        let (cos, sin) = (1.0 / s, t / s);
        let k = Matrix3::new(0.0, 0.0, v[0] / t, 0.0, 0.0, v[1] / t, -v[0] / t, -v[1] / t, 0.0);
        Matrix3::identity() + k * sin + k * k * (1.0 - cos)
    };
    // B = [I | −v] · Rv[:, 0..2].
    let b00 = rv[(0, 0)] - v[0] * rv[(2, 0)];
    let b01 = rv[(0, 1)] - v[0] * rv[(2, 1)];
    let b10 = rv[(1, 0)] - v[1] * rv[(2, 0)];
    let b11 = rv[(1, 1)] - v[1] * rv[(2, 1)];
    let det = b00 * b11 - b01 * b10;
    if !(det.abs() > 1e-14) {
        return None;
    }
    let (i00, i01, i10, i11) = (b11 / det, -b01 / det, -b10 / det, b00 / det);
    let a00 = i00 * j[0][0] + i01 * j[1][0];
    let a01 = i00 * j[0][1] + i01 * j[1][1];
    let a10 = i10 * j[0][0] + i11 * j[1][0];
    let a11 = i10 * j[0][1] + i11 * j[1][1];
    // Largest singular value of A.
    let (p, q, r) = (a00 * a00 + a01 * a01, a00 * a10 + a01 * a11, a10 * a10 + a11 * a11);
    let gamma = (0.5 * (p + r + ((p - r) * (p - r) + 4.0 * q * q).sqrt())).sqrt();
    if !(gamma > 1e-14 && gamma.is_finite()) {
        return None;
    }
    let (r00, r01, r10, r11) = (a00 / gamma, a01 / gamma, a10 / gamma, a11 / gamma);
    let h00 = 1.0 - r00 * r00 - r10 * r10;
    let h11 = 1.0 - r01 * r01 - r11 * r11;
    let h01 = -r00 * r01 - r10 * r11;
    let b0 = h00.max(0.0).sqrt();
    let b1 = if h01 < 0.0 { -h11.max(0.0).sqrt() } else { h11.max(0.0).sqrt() };
    let col0 = Vector3::new(r00, r10, b0);
    let col1 = Vector3::new(r01, r11, b1);
    let d = col0.cross(&col1);
    let m1 = Matrix3::new(r00, r01, d.x, r10, r11, d.y, b0, b1, d.z);
    let m2 = Matrix3::new(r00, r01, -d.x, r10, r11, -d.y, -b0, -b1, d.z);
    let (rot1, rot2) = (rv * m1, rv * m2);
    (rot1.iter().chain(rot2.iter()).all(|x| x.is_finite())).then_some((rot1, rot2))
}

/// Least-squares translation for a known rotation (IPPE's `estT`): solves
/// `t_x − u·t_z = u·P_z − P_x`, `t_y − v·t_z = v·P_z − P_y` with `P = R·X`.
pub(super) fn ippe_translation(
    r: &Matrix3<f64>,
    world: &[Vector3<f64>],
    uv: &[[f64; 2]],
) -> Option<Vector3<f64>> {
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for (x, q) in world.iter().zip(uv) {
        let p = r * x;
        let (u, v) = (q[0], q[1]);
        let (bx, by) = (u * p.z - p.x, v * p.z - p.y);
        ata[(0, 0)] += 1.0;
        ata[(1, 1)] += 1.0;
        ata[(0, 2)] -= u;
        ata[(1, 2)] -= v;
        ata[(2, 2)] += u * u + v * v;
        atb += Vector3::new(bx, by, -u * bx - v * by);
    }
    ata[(2, 0)] = ata[(0, 2)];
    ata[(2, 1)] = ata[(1, 2)];
    let t = ata.cholesky()?.solve(&atb);
    t.iter().all(|v| v.is_finite()).then_some(t)
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::geometry::pnp::test_support::*;

    #[test]
    fn ippe_recovers_an_exact_pose_from_four_points() {
        let cam = cam1000();
        for (h, t) in [(0.0, 0.0), (33.0, 25.0), (180.0, 45.0), (300.0, 10.0)] {
            let truth = look_pose(h, t, [5.0, -3.0, 40.0]);
            let s = scene(&cam, &truth, 4, 0.0, 0.0, 11);
            let poses = solve_planar_ippe(&s.corr, &cam).unwrap();
            assert!(!poses.is_empty());
            let best = &poses[0];
            assert!(dist(best.centre(), truth.centre()) < 1e-6, "{:?}", best.centre());
            assert!(rotation_angle(&best.rotation, &truth.rotation) < 1e-8);
        }
    }
}

//! Pooled planar RANSAC PnP with Levenberg–Marquardt refinement, a position
//! covariance and trust checks (spec §6.3–6.4, §9 rows 17–19).
//!
//! # Frames
//!
//! * **World**: a local metric frame (east, north, up) in metres
//!   ([`crate::geo::projection::LocalFrame`]). The points must lie on or near a
//!   *horizontal* plane `z = const` (tile keypoints lifted to the ground,
//!   normally `z = 0`). The solver subtracts the points' mean internally, so
//!   raw UTM magnitudes are also accepted (spec §9 row 17).
//! * **Camera**: OpenCV's (x right, y down, z forward). A [`Pose`] maps world
//!   to camera, `x_cam = R·X + t`; the camera centre is `C = −Rᵀt`.
//! * **Pixels**: the crate's pixel-centre convention ([`crate::imagery::camera`]).
//!
//! # Method
//!
//! 1. **Minimal solver**: 4 correspondences → normalized-DLT homography between
//!    the plane's (E, N) and normalized image coordinates → both poses of
//!    IPPE (Collins & Bartoli 2014, "Infinitesimal Plane-based Pose
//!    Estimation", IJCV 109(3)). Samples whose world or image points have
//!    three nearly collinear points are skipped ([`MIN_SAMPLE_SHAPE`]).
//! 2. **RANSAC**: samples from [`SplitMix64`] with the caller's seed; a point
//!    is an inlier iff its squared reprojection error is ≤ threshold² and it
//!    is in front of the camera (OpenCV's rule); hypotheses with a sample
//!    point behind the camera or the camera not above the plane are dropped;
//!    the most inliers wins (ties: smaller inlier error sum). By default the
//!    whole sample budget is spent; with a smaller `min_iterations` the
//!    count adapts to the inlier ratio and `confidence` as in OpenCV
//!    ([`DEFAULT_MIN_ITERATIONS`]).
//! 3. **Refinement**: Levenberg–Marquardt on all inliers of
//!    `Σ ‖p − π(K(R·X + t))‖²` (pixels; the paper's Eq. (pnp), the cost of
//!    OpenCV's `SOLVEPNP_ITERATIVE`), over 6 DoF parametrized as a rotation
//!    perturbation and the camera centre C. It starts from the RANSAC pose and
//!    from both IPPE poses of all inliers, and keeps the lowest cost, so the
//!    planar two-fold ambiguity cannot leave it in the wrong minimum. Inliers
//!    are then recomputed and LM re-run while the set changes (at most
//!    [`MAX_INLIER_REFINEMENTS`] times).
//! 4. **Covariance**: `σ²(JᵀJ)⁻¹` at the optimum with `σ² = SSR / (2n − 6)`;
//!    the east/north block of C is reported directly.
//! 5. **Trust checks** turn a fix into [`PnpOutcome::Untrusted`] with a
//!    [`PnpRejection`]: too few inliers, camera not above the plane, inliers
//!    collinear or in a tiny image patch, RMSE too high, position too
//!    uncertain. Not enough evidence is never an `Err` and never a silent
//!    wrong fix.
//!
//! General (non-planar) 3-D scenes are **not** supported: world points whose
//! height varies by more than [`MAX_RELIEF_RATIO`] of their horizontal spread
//! are rejected with [`PnpRejection::NotPlanar`]. Smaller relief is fine: the
//! minimal solver ignores it, but scoring and LM use the full 3-D points.
//!
//! # Thresholds and image size
//!
//! The pixel thresholds ([`DEFAULT_REPROJECTION_THRESHOLD_PX`],
//! [`DEFAULT_MAX_RMSE_PX`]) are those of the paper's 500 × 500 query
//! ([`REFERENCE_IMAGE_SIZE_PX`]). For another image size use
//! [`PnpParams::scaled_for_image`].
//!
//! All trigonometry goes through `libm` and all linear algebra is plain
//! arithmetic and `sqrt`, so native and `wasm32` builds give identical bits.

// Negated comparisons (`!(x > 0.0)`) are deliberate throughout: they also
// reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod nadir;

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use crate::imagery::camera::Camera;
use crate::rng::SplitMix64;
use crate::{Error, Result};

/// RANSAC inlier threshold on the reprojection error, in pixels of a
/// [`REFERENCE_IMAGE_SIZE_PX`]-sized query (spec §6.3: OpenCV
/// `reprojectionError = 10`). Scale with [`PnpParams::scaled_for_image`].
pub const DEFAULT_REPROJECTION_THRESHOLD_PX: f64 = 10.0;

/// Side in pixels of the square query image the paper's pixel thresholds refer
/// to (spec §6.2, S = 500).
pub const REFERENCE_IMAGE_SIZE_PX: f64 = 500.0;

/// Most RANSAC samples drawn (spec §6.3: `iterationsCount = 5000`).
pub const DEFAULT_MAX_ITERATIONS: u32 = 5000;

/// Samples drawn before the adaptive stopping rule may end RANSAC: by
/// default the whole budget ([`DEFAULT_MAX_ITERATIONS`]).
///
/// The rule (OpenCV's) stops once one all-inlier sample has been drawn with
/// probability `confidence`, which is not the same as having drawn a good
/// one: a sample of four noisy inliers close together gives a poor pose
/// whose consensus is smaller, and which consensus wins then depends on the
/// sample sequence. Measured on the OrthoLoC frame (80 inliers): stopping
/// by the rule gave 5.3 m / 4.0° or 1.7 m / 2.2° from the true pose
/// depending only on the order of the pooled pairs; the whole budget gave
/// 1.9 m / 2.2°, for about 60 ms of scoring natively. Set 0 for OpenCV's
/// behaviour.
pub const DEFAULT_MIN_ITERATIONS: u32 = DEFAULT_MAX_ITERATIONS;

/// RANSAC confidence that at least one all-inlier sample was drawn
/// (spec §6.3: OpenCV's default 0.99).
pub const DEFAULT_CONFIDENCE: f64 = 0.99;

/// Fewest inliers a trusted fix needs (spec §9 row 17: "≥ 4, preferably ≥ 6").
pub const MIN_INLIERS: usize = 6;

/// Correspondences in a minimal sample of the planar solver.
pub const MIN_SAMPLE_SIZE: usize = 4;

/// Largest RMS reprojection error of the inliers, in pixels at
/// [`REFERENCE_IMAGE_SIZE_PX`], for a trusted fix.
///
/// Inliers are within 10 px by construction; residuals spread uniformly over
/// that disc (a fit to noise) have an RMS of 10/√2 ≈ 7.1 px, while a correct
/// fit with Gaussian noise σ has about σ·√2. 6 px thus accepts σ up to about
/// 4 px and rejects fits whose inliers are scattered over the whole threshold.
pub const DEFAULT_MAX_RMSE_PX: f64 = 6.0;

/// Most Levenberg–Marquardt iterations per refinement.
pub const DEFAULT_LM_MAX_ITERATIONS: u32 = 100;

/// Largest standard deviation, in metres, of the camera centre along its
/// worst horizontal direction (from the covariance) for a trusted fix.
///
/// 25 m is half the 50 m recall radius of spec §9 row 20: a fix less certain
/// than that cannot tell neighbouring candidate tiles apart.
pub const DEFAULT_MAX_POSITION_STD_M: f64 = 25.0;

/// Largest height variation of the world points (max |z − mean z|) as a
/// fraction of their horizontal RMS spread; beyond it the scene is not
/// planar and is rejected ([`PnpRejection::NotPlanar`]).
pub const MAX_RELIEF_RATIO: f64 = 0.1;

/// Smallest `2·area / longest side²` of every triangle of a minimal sample
/// (world E/N and normalized image points alike); flatter samples are nearly
/// collinear and skipped. 0.01 = the third point is off the line by 1 % of
/// the longest side.
pub const MIN_SAMPLE_SHAPE: f64 = 0.01;

/// Smallest ratio of the minor to the major principal standard deviation of
/// the inliers' world (E, N) points; below it they are nearly collinear and
/// the pose is degenerate (a 200 m × 6 m strip is at 0.03).
pub const MIN_WORLD_ASPECT: f64 = 0.03;

/// Smallest major principal standard deviation of the inliers' pixels, as a
/// fraction of the image's shorter side. Points spread uniformly over the
/// image are at about 0.29; 0.02 corresponds to a patch about 7 % of the
/// shorter side across, too small to fix the pose.
pub const MIN_IMAGE_SPREAD: f64 = 0.02;

/// Most correspondences accepted in one solve (10⁵, against the few
/// thousand pooled inliers of 5 candidates): bounds RANSAC's cost at
/// 5000 samples × 2 poses × 10⁵ projections.
pub const MAX_CORRESPONDENCES: usize = 100_000;

/// Largest accepted [`PnpParams::max_iterations`] and
/// [`PnpParams::min_iterations`], RANSAC samples: 200 times the default
/// 5000. Each sample scores every correspondence, so this bounds a solve of
/// a thousand pooled pairs at about 10⁹ projections (seconds); a request of
/// 2³² − 1 would run for days.
pub const MAX_RANSAC_ITERATIONS: u32 = 1_000_000;

/// Largest accepted [`PnpParams::lm_max_iterations`], Levenberg–Marquardt
/// iterations per refinement: 100 times the default 100. LM converges in
/// tens of iterations or not at all; each one is a pass over the inliers.
pub const MAX_LM_ITERATIONS: u32 = 10_000;

/// Most times inliers are recomputed after LM and LM re-run on the new set.
pub const MAX_INLIER_REFINEMENTS: u32 = 3;

/// Relative decrease of the LM cost below which LM stops.
const LM_COST_TOLERANCE: f64 = 1e-15;

/// Initial and limiting Marquardt damping factors.
const LM_INITIAL_DAMPING: f64 = 1e-3;
const LM_MAX_DAMPING: f64 = 1e10;

/// One 2-D ↔ 3-D correspondence.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Correspondence {
    /// Query pixel, pixel-centre convention, in the image the [`Camera`]
    /// describes.
    pub image_px: [f64; 2],
    /// World point (east, north, up) in metres, local frame.
    pub world_m: [f64; 3],
}

/// Parameters of [`solve_planar_pnp`]. `Default` gives the spec's values for
/// a 500 × 500 query; fields missing when deserializing take those values.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PnpParams {
    /// Inlier threshold on the reprojection error, pixels (> 0).
    pub threshold_px: f64,
    /// Most RANSAC samples (1 ..= [`MAX_RANSAC_ITERATIONS`]).
    pub max_iterations: u32,
    /// Samples drawn before the adaptive stop may apply
    /// ([`DEFAULT_MIN_ITERATIONS`], ≤ [`MAX_RANSAC_ITERATIONS`]); at most
    /// `max_iterations` are drawn.
    pub min_iterations: u32,
    /// RANSAC confidence, strictly between 0 and 1.
    pub confidence: f64,
    /// Seed of the RANSAC sampler.
    pub seed: u64,
    /// Fewest inliers for a trusted fix (≥ [`MIN_SAMPLE_SIZE`]).
    pub min_inliers: usize,
    /// Largest inlier RMS reprojection error for a trusted fix, pixels (> 0).
    pub max_rmse_px: f64,
    /// Most LM iterations per refinement (0 keeps the RANSAC pose;
    /// ≤ [`MAX_LM_ITERATIONS`]).
    pub lm_max_iterations: u32,
    /// Largest horizontal standard deviation of the centre for a trusted fix,
    /// metres (> 0; `f64::INFINITY` disables the check).
    pub max_position_std_m: f64,
}

impl Default for PnpParams {
    fn default() -> Self {
        PnpParams {
            threshold_px: DEFAULT_REPROJECTION_THRESHOLD_PX,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            min_iterations: DEFAULT_MIN_ITERATIONS,
            confidence: DEFAULT_CONFIDENCE,
            seed: 0,
            min_inliers: MIN_INLIERS,
            max_rmse_px: DEFAULT_MAX_RMSE_PX,
            lm_max_iterations: DEFAULT_LM_MAX_ITERATIONS,
            max_position_std_m: DEFAULT_MAX_POSITION_STD_M,
        }
    }
}

impl PnpParams {
    /// These parameters with the pixel thresholds (`threshold_px`,
    /// `max_rmse_px`) rescaled from a [`REFERENCE_IMAGE_SIZE_PX`] query to
    /// an image of `width × height` pixels.
    ///
    /// The paper's query is the photo's central square resized to 500 px
    /// (spec §6.2, §7.3), so the factor is `min(width, height) / 500`:
    /// 4.5 for a 4000 × 2250 photo (10 px → 45 px).
    pub fn scaled_for_image(&self, width: u32, height: u32) -> PnpParams {
        self.scaled_by(width.min(height).max(1) as f64 / REFERENCE_IMAGE_SIZE_PX)
    }

    /// These parameters with both pixel thresholds multiplied by `f`.
    fn scaled_by(&self, f: f64) -> PnpParams {
        PnpParams {
            threshold_px: self.threshold_px * f,
            max_rmse_px: self.max_rmse_px * f,
            ..*self
        }
    }

    /// [`PnpParams::scaled_for_image`] for keypoints detected in a view that
    /// shows the photo at `1 / photo_px_per_feature_px` of its size: the
    /// factor is the larger of `min(width, height) / 500` and
    /// `photo_px_per_feature_px` (the thresholds stay in pixels of the image
    /// the network saw, as in the paper, and never drop below the photo-size
    /// scaling). A Brighton photo (4000 × 2250) seen at 0.038: 26.1 instead of
    /// 4.5. Non-finite or non-positive factors are ignored.
    pub fn scaled_for_features(
        &self,
        width: u32,
        height: u32,
        photo_px_per_feature_px: f64,
    ) -> PnpParams {
        let by_size = width.min(height).max(1) as f64 / REFERENCE_IMAGE_SIZE_PX;
        let f = if photo_px_per_feature_px.is_finite() && photo_px_per_feature_px > 0.0 {
            photo_px_per_feature_px.max(by_size)
        } else {
            by_size
        };
        PnpParams {
            threshold_px: self.threshold_px * f,
            max_rmse_px: self.max_rmse_px * f,
            ..*self
        }
    }

    /// Checks the ranges documented on each field ([`Error::BadInput`]
    /// naming the field otherwise).
    pub fn validate(&self) -> Result<()> {
        let positive = |what: &str, v: f64| {
            if v > 0.0 && !v.is_nan() {
                Ok(())
            } else {
                Err(Error::bad_input(
                    format!("PnP parameter {what}"),
                    format!("{v} is not positive"),
                ))
            }
        };
        positive("threshold_px", self.threshold_px)?;
        if !self.threshold_px.is_finite() {
            return Err(Error::bad_input("PnP parameter threshold_px", "is not finite"));
        }
        positive("max_rmse_px", self.max_rmse_px)?;
        positive("max_position_std_m", self.max_position_std_m)?;
        if self.max_iterations == 0 {
            return Err(Error::bad_input("PnP parameter max_iterations", "is zero"));
        }
        for (what, v, max) in [
            ("max_iterations", self.max_iterations, MAX_RANSAC_ITERATIONS),
            ("min_iterations", self.min_iterations, MAX_RANSAC_ITERATIONS),
            ("lm_max_iterations", self.lm_max_iterations, MAX_LM_ITERATIONS),
        ] {
            if v > max {
                return Err(Error::bad_input(
                    format!("PnP parameter {what}"),
                    format!("{v} is more than the largest accepted, {max}"),
                ));
            }
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(Error::bad_input(
                "PnP parameter confidence",
                format!("{} is not strictly between 0 and 1", self.confidence),
            ));
        }
        if self.min_inliers < MIN_SAMPLE_SIZE {
            return Err(Error::bad_input(
                "PnP parameter min_inliers",
                format!("{} is below the minimal sample size {MIN_SAMPLE_SIZE}", self.min_inliers),
            ));
        }
        Ok(())
    }
}

/// A rigid world → camera transform: `x_cam = rotation · X + translation`
/// (metres; camera frame x right, y down, z forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation world → camera (its rows are the camera axes in world axes).
    pub rotation: Matrix3<f64>,
    /// Translation in the camera frame, metres.
    pub translation: Vector3<f64>,
}

impl serde::Serialize for Pose {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        #[derive(serde::Serialize)]
        struct Plain {
            rotation: [[f64; 3]; 3],
            translation: [f64; 3],
        }
        let r = &self.rotation;
        Plain {
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            translation: [self.translation.x, self.translation.y, self.translation.z],
        }
        .serialize(s)
    }
}

impl Pose {
    /// The pose whose rotation is `rotation` and whose camera centre is
    /// `centre` (world metres): `t = −R·C`.
    pub fn from_centre(rotation: Matrix3<f64>, centre: [f64; 3]) -> Pose {
        Pose { rotation, translation: -(rotation * Vector3::from(centre)) }
    }

    /// Camera centre in world metres, `C = −Rᵀt`.
    pub fn centre(&self) -> [f64; 3] {
        let c = -(self.rotation.transpose() * self.translation);
        [c.x, c.y, c.z]
    }

    /// A world point in the camera frame, metres.
    pub fn transform(&self, world_m: [f64; 3]) -> [f64; 3] {
        let p = self.rotation * Vector3::from(world_m) + self.translation;
        [p.x, p.y, p.z]
    }

    /// Pixel of a world point, or `None` when it is not in front of the camera.
    pub fn project(&self, camera: &Camera, world_m: [f64; 3]) -> Option<[f64; 2]> {
        camera.project(self.transform(world_m))
    }

    /// Heading in degrees clockwise from north, in `[0, 360)`.
    ///
    /// It is the azimuth of the horizontal part of `z_cam − y_cam` (optical
    /// axis plus image-up, in world axes). For a nadir camera that is the
    /// direction the top of the image points to (DJI's gimbal yaw); for a
    /// forward-looking camera it is the direction it looks; for a camera
    /// without roll the two agree at every tilt. When that vector is vertical
    /// (a camera looking 45° up or down while upside down), it falls back to
    /// the image-right axis turned 90° anticlockwise.
    pub fn heading_deg(&self) -> f64 {
        let r = &self.rotation;
        let (de, dn) = (r[(2, 0)] - r[(1, 0)], r[(2, 1)] - r[(1, 1)]);
        let az = if de * de + dn * dn > 1e-18 {
            libm::atan2(de, dn).to_degrees()
        } else {
            libm::atan2(r[(0, 0)], r[(0, 1)]).to_degrees() - 90.0
        };
        wrap_degrees(az)
    }

    /// Angle in degrees, in `[0, 180]`, between the optical axis and nadir
    /// (straight down): 0 for a nadir camera, 90 for a horizontal one.
    pub fn tilt_deg(&self) -> f64 {
        let down = -self.rotation[(2, 2)];
        libm::acos(down.clamp(-1.0, 1.0)).to_degrees()
    }
}

fn wrap_degrees(a: f64) -> f64 {
    let w = a % 360.0;
    let w = if w < 0.0 { w + 360.0 } else { w };
    if w >= 360.0 {
        0.0
    } else {
        w
    }
}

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

/// A refined camera pose with its quality figures.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PnpSolution {
    /// World → camera pose in the caller's world frame.
    pub pose: Pose,
    /// Camera centre (east, north, up) in metres, in the caller's world
    /// frame: `up` is the height above the frame's `z = 0` plane.
    pub centre_m: [f64; 3],
    /// [`Pose::heading_deg`]: image-up / optical-axis azimuth, degrees
    /// clockwise from north, `[0, 360)`.
    pub heading_deg: f64,
    /// [`Pose::tilt_deg`]: optical axis from nadir, degrees.
    pub tilt_deg: f64,
    /// Indices into the input of the correspondences LM was fitted on,
    /// ascending.
    pub inliers: Vec<usize>,
    /// RMS reprojection error of the inliers, pixels: `sqrt(SSR / n)` with
    /// SSR the sum of squared pixel residual norms.
    pub rmse_px: f64,
    /// Covariance (m²) of the centre's (east, north), `σ²(JᵀJ)⁻¹` with
    /// `σ² = SSR / (2n − 6)`; first order, assumes i.i.d. pixel noise.
    pub covariance_en_m2: [[f64; 2]; 2],
    /// Delete-one-group jackknife covariance (m²) of the centre's (east,
    /// north): the inliers grouped by the [`JACKKNIFE_GRID`]² photo cells
    /// their keypoints lie in, the pose re-fitted without each group
    /// ([`jackknife_covariance`]). Errors that are shared within a part of
    /// the photo — matches on buildings off the ground plane, an
    /// uncorrected lens, a tile registered a little off — move the pose
    /// when that part is left out, which the first-order covariance, built
    /// on independent pixel noise, does not see. `None` with fewer than
    /// [`JACKKNIFE_MIN_GROUPS`] cells holding inliers.
    pub jackknife_covariance_en_m2: Option<[[f64; 2]; 2]>,
    /// RANSAC samples drawn (degenerate ones included).
    pub iterations: u32,
}

impl PnpSolution {
    /// Standard deviation in metres of the centre along its least certain
    /// horizontal direction (√ of the largest eigenvalue of
    /// [`PnpSolution::covariance_en_m2`]).
    pub fn position_std_m(&self) -> f64 {
        let [[a, b], [_, d]] = self.covariance_en_m2;
        sym2_eigen(a, b, d).0.max(0.0).sqrt()
    }
}

/// Why a PnP solve is not trusted.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PnpRejection {
    /// Fewer correspondences than `min_inliers` (or the minimal sample).
    TooFewCorrespondences { needed: usize, got: usize },
    /// World heights vary by `relief_m` against a horizontal spread of
    /// `spread_m` (> [`MAX_RELIEF_RATIO`]); general 3-D is not supported.
    NotPlanar { relief_m: f64, spread_m: f64 },
    /// The geometry cannot determine a pose (collinear points, a tiny patch,
    /// no valid sample, a singular normal matrix).
    Degenerate { reason: String },
    /// No hypothesis had its sample in front of the camera with the camera
    /// above the plane (for example mirrored world coordinates).
    BehindCamera,
    /// Every RANSAC hypothesis contradicted the recorded height or heading
    /// ([`crate::geometry::pnp::nadir::NadirPrior`]).
    NoHypothesisFitsPrior,
    /// The best pose has fewer inliers than `min_inliers`.
    TooFewInliers { needed: usize, got: usize },
    /// The refined camera centre is not above the points' plane.
    BelowGround { height_m: f64 },
    /// The inliers' RMS reprojection error exceeds `max_rmse_px`.
    HighRmse { rmse_px: f64, max_px: f64 },
    /// The centre's horizontal standard deviation exceeds `max_position_std_m`.
    Uncertain { std_m: f64, max_m: f64 },
}

impl std::fmt::Display for PnpRejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PnpRejection::TooFewCorrespondences { needed, got } => {
                write!(f, "too few correspondences: needed {needed}, got {got}")
            }
            PnpRejection::NotPlanar { relief_m, spread_m } => write!(
                f,
                "world points are not planar: heights vary by {relief_m:.2} m over a {spread_m:.2} m spread"
            ),
            PnpRejection::Degenerate { reason } => write!(f, "degenerate geometry: {reason}"),
            PnpRejection::BehindCamera => {
                f.write_str("no pose puts the points in front of a camera above the ground")
            }
            PnpRejection::NoHypothesisFitsPrior => {
                f.write_str("no pose hypothesis agrees with the recorded height and heading")
            }
            PnpRejection::TooFewInliers { needed, got } => {
                write!(f, "too few inliers: needed {needed}, got {got}")
            }
            PnpRejection::BelowGround { height_m } => {
                write!(f, "camera centre is {height_m:.2} m above the ground plane, not above it")
            }
            PnpRejection::HighRmse { rmse_px, max_px } => {
                let (v, m) = distinct_decimals(*rmse_px, *max_px);
                write!(f, "inlier RMSE {v} px exceeds {m} px")
            }
            PnpRejection::Uncertain { std_m, max_m } => {
                let (v, m) = distinct_decimals(*std_m, *max_m);
                write!(f, "position standard deviation {v} m exceeds {m} m")
            }
        }
    }
}

/// `value` and the `limit` it exceeds with two decimals, or as many more
/// (up to six) as it takes for them not to read the same.
fn distinct_decimals(value: f64, limit: f64) -> (String, String) {
    for d in 2..6 {
        let (v, m) = (format!("{value:.d$}"), format!("{limit:.d$}"));
        if v != m {
            return (v, m);
        }
    }
    (format!("{value:.6}"), format!("{limit:.6}"))
}

/// Result of [`solve_planar_pnp`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum PnpOutcome {
    /// A fix that passed every trust check.
    Solved(PnpSolution),
    /// No trusted fix; `best` is the refined pose when one was computed, for
    /// diagnostics only.
    Untrusted { rejection: PnpRejection, best: Option<PnpSolution> },
}

impl PnpOutcome {
    /// The trusted solution, if any.
    pub fn solved(&self) -> Option<&PnpSolution> {
        match self {
            PnpOutcome::Solved(s) => Some(s),
            PnpOutcome::Untrusted { .. } => None,
        }
    }
}

/// Points prepared for solving: world minus its mean, normalized image
/// coordinates, pixel observations.
struct Problem<'a> {
    camera: &'a Camera,
    origin: Vector3<f64>,
    world: Vec<Vector3<f64>>,
    uv: Vec<[f64; 2]>,
    px: Vec<[f64; 2]>,
}

/// A pose in the problem's local frame: rotation and camera centre.
#[derive(Clone, Copy, Debug)]
struct LocalPose {
    r: Matrix3<f64>,
    c: Vector3<f64>,
}

impl LocalPose {
    fn from_rt(r: Matrix3<f64>, t: Vector3<f64>) -> LocalPose {
        LocalPose { r, c: -(r.transpose() * t) }
    }
}

impl Problem<'_> {
    /// Squared pixel reprojection error of point `i`, `None` if it is not in
    /// front of the camera.
    fn sq_error(&self, pose: &LocalPose, i: usize) -> Option<f64> {
        let p = pose.r * (self.world[i] - pose.c);
        if !(p.z > 0.0) {
            return None;
        }
        let ex = self.camera.fx * (p.x / p.z - self.uv[i][0]);
        let ey = self.camera.fy * (p.y / p.z - self.uv[i][1]);
        Some(ex * ex + ey * ey)
    }

    /// Inlier count and error sum of the inliers.
    fn score(&self, pose: &LocalPose, thr2: f64) -> (usize, f64) {
        let mut count = 0;
        let mut sum = 0.0;
        for i in 0..self.world.len() {
            if let Some(e) = self.sq_error(pose, i) {
                if e <= thr2 {
                    count += 1;
                    sum += e;
                }
            }
        }
        (count, sum)
    }

    fn inliers(&self, pose: &LocalPose, thr2: f64) -> Vec<usize> {
        (0..self.world.len())
            .filter(|&i| self.sq_error(pose, i).is_some_and(|e| e <= thr2))
            .collect()
    }

    fn to_world_pose(&self, pose: &LocalPose) -> Pose {
        Pose::from_centre(
            pose.r,
            [pose.c.x + self.origin.x, pose.c.y + self.origin.y, pose.c.z + self.origin.z],
        )
    }
}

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

/// Camera pose from 2-D ↔ 3-D correspondences of points on a horizontal
/// plane, by RANSAC over minimal planar samples and Levenberg–Marquardt
/// refinement (module docs).
///
/// `Err` only for invalid `camera`/`params`, non-finite input or more than
/// [`MAX_CORRESPONDENCES`] correspondences; insufficient or inconsistent
/// evidence gives [`PnpOutcome::Untrusted`].
pub fn solve_planar_pnp(
    correspondences: &[Correspondence],
    camera: &Camera,
    params: &PnpParams,
) -> Result<PnpOutcome> {
    camera.validate()?;
    params.validate()?;
    let untrusted = |rejection| Ok(PnpOutcome::Untrusted { rejection, best: None });
    let needed = params.min_inliers.max(MIN_SAMPLE_SIZE);
    if correspondences.len() > MAX_CORRESPONDENCES {
        return Err(Error::limit(
            "PnP correspondences",
            MAX_CORRESPONDENCES as u64,
            correspondences.len() as u64,
        ));
    }
    let problem = prepare(correspondences, camera)?;
    let n = problem.world.len();
    if n < needed {
        return untrusted(PnpRejection::TooFewCorrespondences { needed, got: n });
    }

    let en: Vec<[f64; 2]> = problem.world.iter().map(|p| [p.x, p.y]).collect();
    let (spread_major, spread_minor) = principal_stds(&en);
    let spread = (spread_major * spread_major + spread_minor * spread_minor).sqrt();
    let relief = problem.world.iter().fold(0.0f64, |m, p| m.max(p.z.abs()));
    if !(spread > 0.0) {
        return untrusted(PnpRejection::Degenerate { reason: "all world points coincide".into() });
    }
    if relief > MAX_RELIEF_RATIO * spread {
        return untrusted(PnpRejection::NotPlanar { relief_m: relief, spread_m: spread });
    }
    if spread_minor < MIN_WORLD_ASPECT * spread_major {
        return untrusted(PnpRejection::Degenerate {
            reason: format!(
                "world points are nearly collinear (principal spreads {spread_major:.3} m and {spread_minor:.3} m)"
            ),
        });
    }

    let thr2 = params.threshold_px * params.threshold_px;
    let ransac = run_ransac(&problem, params, thr2);
    let Some(best) = ransac.best else {
        let rejection = if ransac.cheirality_failures > 0 {
            PnpRejection::BehindCamera
        } else {
            PnpRejection::Degenerate { reason: "no minimal sample was non-degenerate".into() }
        };
        return untrusted(rejection);
    };

    let Some(fit) = refine(&problem, best.pose, thr2, params.lm_max_iterations) else {
        let got = best.count;
        let rejection = if got < needed {
            PnpRejection::TooFewInliers { needed, got }
        } else {
            PnpRejection::Degenerate {
                reason: "the normal matrix of the refinement is singular".into(),
            }
        };
        return untrusted(rejection);
    };

    let solution = make_solution(&problem, &fit, ransac.iterations, params.lm_max_iterations);
    let rejection = trust_check(&problem, &fit, &solution, params, needed);
    Ok(match rejection {
        None => PnpOutcome::Solved(solution),
        Some(rejection) => PnpOutcome::Untrusted { rejection, best: Some(solution) },
    })
}

/// Validates the input and moves it to the local frame around the mean.
fn prepare<'a>(correspondences: &[Correspondence], camera: &'a Camera) -> Result<Problem<'a>> {
    let n = correspondences.len();
    let mut origin = Vector3::zeros();
    for (i, c) in correspondences.iter().enumerate() {
        if !c.image_px.iter().chain(c.world_m.iter()).all(|v| v.is_finite()) {
            return Err(Error::bad_input(
                format!("PnP correspondence {i}"),
                "has a non-finite coordinate",
            ));
        }
        origin += Vector3::from(c.world_m);
    }
    if n > 0 {
        origin /= n as f64;
    }
    let world: Vec<Vector3<f64>> =
        correspondences.iter().map(|c| Vector3::from(c.world_m) - origin).collect();
    if world.iter().any(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
        return Err(Error::bad_input("PnP world points", "are too large to centre"));
    }
    let uv = correspondences.iter().map(|c| camera.normalize(c.image_px)).collect();
    let px = correspondences.iter().map(|c| c.image_px).collect();
    Ok(Problem { camera, origin, world, uv, px })
}

struct Hypothesis {
    pose: LocalPose,
    count: usize,
    sum: f64,
}

struct RansacResult {
    best: Option<Hypothesis>,
    iterations: u32,
    cheirality_failures: usize,
}

fn run_ransac(problem: &Problem, params: &PnpParams, thr2: f64) -> RansacResult {
    let n = problem.world.len();
    let mut rng = SplitMix64::new(params.seed);
    let mut best: Option<Hypothesis> = None;
    let mut cheirality_failures = 0;
    let mut limit = params.max_iterations as u64;
    let mut iterations: u64 = 0;
    let mut sample = [0usize; MIN_SAMPLE_SIZE];
    while iterations < limit {
        iterations += 1;
        if !rng.distinct_indices(n, &mut sample) {
            break;
        }
        let world: [[f64; 2]; 4] = sample.map(|i| [problem.world[i].x, problem.world[i].y]);
        let image: [[f64; 2]; 4] = sample.map(|i| problem.uv[i]);
        if sample_is_degenerate(&world) || sample_is_degenerate(&image) {
            continue;
        }
        for pose in ippe_poses(problem, &sample).into_iter().flatten() {
            let in_front = sample.iter().all(|&i| (pose.r * (problem.world[i] - pose.c)).z > 0.0);
            if !in_front || !(pose.c.z > 0.0) {
                cheirality_failures += 1;
                continue;
            }
            let (count, sum) = problem.score(&pose, thr2);
            let better = match &best {
                None => true,
                Some(b) => count > b.count || (count == b.count && sum < b.sum),
            };
            if better {
                let needed = ransac_iterations_needed(
                    params.confidence,
                    count as f64 / n as f64,
                    MIN_SAMPLE_SIZE,
                    params.max_iterations as u64,
                );
                limit = limit.min(needed.max(u64::from(params.min_iterations)));
                best = Some(Hypothesis { pose, count, sum });
            }
        }
    }
    RansacResult { best, iterations: iterations.min(u32::MAX as u64) as u32, cheirality_failures }
}

/// OpenCV's `RANSACUpdateNumIters` for a 4-point model: the number of
/// samples after which, with inlier ratio `inlier_ratio`, an all-inlier sample
/// has been drawn with probability `confidence`; at most `max`.
pub(crate) fn ransac_iterations_needed(
    confidence: f64,
    inlier_ratio: f64,
    sample_size: usize,
    max: u64,
) -> u64 {
    let w = inlier_ratio.clamp(0.0, 1.0);
    let num = (1.0 - confidence.clamp(0.0, 1.0)).max(f64::MIN_POSITIVE);
    let all_inliers = (0..sample_size).fold(1.0, |p, _| p * w);
    let denom = 1.0 - all_inliers;
    if denom < f64::MIN_POSITIVE {
        return 0;
    }
    let (num, denom) = (libm::log(num), libm::log(denom));
    if denom >= 0.0 || -num >= max as f64 * -denom {
        max
    } else {
        libm::round(num / denom) as u64
    }
}

/// True when some three of the four points are nearly collinear
/// ([`MIN_SAMPLE_SHAPE`]) or two coincide.
fn sample_is_degenerate(p: &[[f64; 2]; 4]) -> bool {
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

/// Both IPPE poses for the correspondences `idx` (≥ 4), in the local frame;
/// `None` entries when the homography or a pose cannot be formed.
fn ippe_poses(problem: &Problem, idx: &[usize]) -> [Option<LocalPose>; 2] {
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
/// pairs, or `None` when either set collapses to a point.
#[allow(clippy::needless_range_loop)]
fn homography_dlt(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let [ss, sx, sy] = hartley(src)?;
    let [ds, dx, dy] = hartley(dst)?;
    let mut ata = [[0.0f64; 9]; 9];
    for (s, d) in src.iter().zip(dst) {
        let (x, y) = (ss * (s[0] - sx), ss * (s[1] - sy));
        let (u, v) = (ds * (d[0] - dx), ds * (d[1] - dy));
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
    let h = jacobi_min_eigenvector(ata);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    // H = Td⁻¹ · Ĥ · Ts with T(p) = s·(p − mean).
    let t_src = Matrix3::new(ss, 0.0, -ss * sx, 0.0, ss, -ss * sy, 0.0, 0.0, 1.0);
    let t_dst_inv = Matrix3::new(1.0 / ds, 0.0, dx, 0.0, 1.0 / ds, dy, 0.0, 0.0, 1.0);
    let h = t_dst_inv * hn * t_src;
    h.iter().all(|v| v.is_finite()).then_some(h)
}

/// Hartley normalization of a point set: `[s, mean_x, mean_y]` such that
/// `s·(p − mean)` has mean distance √2 from the origin, or `None` when all
/// points coincide.
fn hartley(p: &[[f64; 2]]) -> Option<[f64; 3]> {
    let n = p.len() as f64;
    let (mx, my) = p.iter().fold((0.0, 0.0), |(a, b), q| (a + q[0], b + q[1]));
    let (mx, my) = (mx / n, my / n);
    let mean_dist = p
        .iter()
        .map(|q| {
            let (dx, dy) = (q[0] - mx, q[1] - my);
            (dx * dx + dy * dy).sqrt()
        })
        .sum::<f64>()
        / n;
    if !(mean_dist > 0.0 && mean_dist.is_finite()) {
        return None;
    }
    Some([std::f64::consts::SQRT_2 / mean_dist, mx, my])
}

/// Eigenvector of the smallest eigenvalue of a symmetric 9 × 9 matrix, by
/// cyclic Jacobi rotations (plain arithmetic and `sqrt`: bit-reproducible).
#[allow(clippy::needless_range_loop)]
fn jacobi_min_eigenvector(mut a: [[f64; 9]; 9]) -> [f64; 9] {
    const N: usize = 9;
    let mut v = [[0.0f64; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..64 {
        let mut off = 0.0;
        let mut diag = 0.0;
        for p in 0..N {
            diag += a[p][p] * a[p][p];
            for q in p + 1..N {
                off += a[p][q] * a[p][q];
            }
        }
        if !(off > 1e-32 * diag) {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                let apq = a[p][q];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = if theta.abs() > 1e150 {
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
                for k in 0..N {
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
        }
    }
    let mut min = 0;
    for i in 1..N {
        if a[i][i] < a[min][min] {
            min = i;
        }
    }
    let mut out = [0.0; N];
    for (k, o) in out.iter_mut().enumerate() {
        *o = v[k][min];
    }
    out
}

/// IPPE's two rotations (Collins & Bartoli 2014, Algorithm 1) from the image
/// `v` of the plane origin (normalized coordinates) and the 2 × 2 Jacobian
/// `j` of the plane → image homography there.
fn ippe_rotations(v: [f64; 2], j: [[f64; 2]; 2]) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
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
fn ippe_translation(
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

/// Rotation matrix of the rotation vector `w` (Rodrigues), via `libm`.
fn exp_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta = w.norm();
    let k = Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0);
    if theta < 1e-12 {
        return Matrix3::identity() + k;
    }
    let (s, c) = (libm::sin(theta), libm::cos(theta));
    Matrix3::identity() + k * (s / theta) + k * k * ((1.0 - c) / (theta * theta))
}

/// Normal equations of the reprojection residuals `r = p − π(K·R·(X − C))`
/// over `idx`, for the parameters (δ, C) with `R ← exp(δ)·R`: `(JᵀJ, Jᵀr,
/// SSR)`. `None` when a point is not in front of the camera.
fn normal_equations(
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

fn ssr_only(problem: &Problem, pose: &LocalPose, idx: &[usize]) -> Option<f64> {
    let mut s = 0.0;
    for &i in idx {
        s += problem.sq_error(pose, i)?;
    }
    Some(s)
}

struct LmFit {
    pose: LocalPose,
    inliers: Vec<usize>,
    ssr: f64,
    jtj: Matrix6<f64>,
}

/// Levenberg–Marquardt on the correspondences `idx` from `init`.
fn levenberg_marquardt(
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
fn refine(problem: &Problem, start: LocalPose, thr2: f64, max_iter: u32) -> Option<LmFit> {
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

fn make_solution(problem: &Problem, fit: &LmFit, iterations: u32, max_iter: u32) -> PnpSolution {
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

fn trust_check(
    problem: &Problem,
    fit: &LmFit,
    solution: &PnpSolution,
    params: &PnpParams,
    needed: usize,
) -> Option<PnpRejection> {
    let got = fit.inliers.len();
    if got < needed {
        return Some(PnpRejection::TooFewInliers { needed, got });
    }
    if !(fit.pose.c.z > 0.0) {
        return Some(PnpRejection::BelowGround { height_m: fit.pose.c.z });
    }
    let en: Vec<[f64; 2]> =
        fit.inliers.iter().map(|&i| [problem.world[i].x, problem.world[i].y]).collect();
    let px: Vec<[f64; 2]> = fit.inliers.iter().map(|&i| problem.px[i]).collect();
    let covariance_ok = fit.jtj.cholesky().is_some();
    inlier_quality_check(&en, &px, problem.camera, solution, params, covariance_ok)
}

/// The trust checks every planar solver shares, on its inliers' world
/// `(east, north)` and pixels: not collinear, not a tiny image patch, RMSE,
/// position uncertainty (`covariance_ok = false` counts as too uncertain).
pub(crate) fn inlier_quality_check(
    en: &[[f64; 2]],
    px: &[[f64; 2]],
    camera: &Camera,
    solution: &PnpSolution,
    params: &PnpParams,
    covariance_ok: bool,
) -> Option<PnpRejection> {
    let (major, minor) = principal_stds(en);
    if !(minor >= MIN_WORLD_ASPECT * major) {
        return Some(PnpRejection::Degenerate {
            reason: format!("inlier world points are nearly collinear (principal spreads {major:.3} m and {minor:.3} m)"),
        });
    }
    let (image_major, _) = principal_stds(px);
    let short_side = camera.width.min(camera.height) as f64;
    if !(image_major >= MIN_IMAGE_SPREAD * short_side) {
        return Some(PnpRejection::Degenerate {
            reason: format!(
                "inliers cover a tiny image patch (spread {image_major:.1} px, image side {short_side} px)"
            ),
        });
    }
    if !(solution.rmse_px <= params.max_rmse_px) {
        return Some(PnpRejection::HighRmse {
            rmse_px: solution.rmse_px,
            max_px: params.max_rmse_px,
        });
    }
    let std_m = solution.position_std_m();
    if !covariance_ok || !(std_m <= params.max_position_std_m) {
        return Some(PnpRejection::Uncertain { std_m, max_m: params.max_position_std_m });
    }
    None
}

/// Principal standard deviations (major, minor) of a 2-D point set.
fn principal_stds(p: &[[f64; 2]]) -> (f64, f64) {
    if p.is_empty() {
        return (0.0, 0.0);
    }
    let n = p.len() as f64;
    let (mx, my) = p.iter().fold((0.0, 0.0), |(a, b), q| (a + q[0], b + q[1]));
    let (mx, my) = (mx / n, my / n);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for q in p {
        let (dx, dy) = (q[0] - mx, q[1] - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let (l1, l2) = sym2_eigen(sxx / n, sxy / n, syy / n);
    (l1.max(0.0).sqrt(), l2.max(0.0).sqrt())
}

/// Eigenvalues (larger, smaller) of the symmetric matrix [[a, b], [b, d]].
pub(crate) fn sym2_eigen(a: f64, b: f64, d: f64) -> (f64, f64) {
    let mean = 0.5 * (a + d);
    let r = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (mean + r, mean - r)
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    const PI: f64 = std::f64::consts::PI;

    /// Camera looking along `heading_deg` (clockwise from north), tilted
    /// `tilt_deg` forward from nadir, no roll, centred at `centre`.
    fn look_pose(heading_deg: f64, tilt_deg: f64, centre: [f64; 3]) -> Pose {
        let (h, t) = (heading_deg.to_radians(), tilt_deg.to_radians());
        let f = Vector3::new(h.sin(), h.cos(), 0.0);
        let right = Vector3::new(h.cos(), -h.sin(), 0.0);
        let up = Vector3::z();
        let z = -up * t.cos() + f * t.sin();
        let y = -(f * t.cos() + up * t.sin());
        let r = Matrix3::from_rows(&[right.transpose(), y.transpose(), z.transpose()]);
        Pose::from_centre(r, centre)
    }

    fn gauss(rng: &mut SplitMix64) -> f64 {
        let u1 = rng.next_f64().max(1e-300);
        let u2 = rng.next_f64();
        (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
    }

    struct Scene {
        corr: Vec<Correspondence>,
        is_inlier: Vec<bool>,
    }

    /// Ground points (z = 0) seen by `pose` at uniformly random pixels of the
    /// region `[x0, x1] × [y0, y1]` (fractions of the image), pixel noise σ,
    /// and a fraction of outliers moved ≥ 50 px at random.
    #[allow(clippy::too_many_arguments)]
    fn scene_in(
        cam: &Camera,
        pose: &Pose,
        n: usize,
        noise_px: f64,
        outlier_frac: f64,
        seed: u64,
        region: [f64; 4],
    ) -> Scene {
        let mut rng = SplitMix64::new(seed);
        let c = Vector3::from(pose.centre());
        let mut corr = Vec::new();
        let mut is_inlier = Vec::new();
        while corr.len() < n {
            let x = (region[0] + (region[1] - region[0]) * rng.next_f64()) * cam.width as f64 - 0.5;
            let y =
                (region[2] + (region[3] - region[2]) * rng.next_f64()) * cam.height as f64 - 0.5;
            let d = pose.rotation.transpose() * Vector3::from(cam.unproject_ray([x, y]));
            if d.z > -0.05 {
                continue;
            }
            let w = c + d * (-c.z / d.z);
            let outlier = rng.next_f64() < outlier_frac;
            let mut px = [x + noise_px * gauss(&mut rng), y + noise_px * gauss(&mut rng)];
            if outlier {
                loop {
                    let q = [
                        rng.next_f64() * cam.width as f64 - 0.5,
                        rng.next_f64() * cam.height as f64 - 0.5,
                    ];
                    if (q[0] - x).hypot(q[1] - y) > 50.0 {
                        px = q;
                        break;
                    }
                }
            }
            corr.push(Correspondence { image_px: px, world_m: [w.x, w.y, 0.0] });
            is_inlier.push(!outlier);
        }
        Scene { corr, is_inlier }
    }

    fn scene(
        cam: &Camera,
        pose: &Pose,
        n: usize,
        noise_px: f64,
        outlier_frac: f64,
        seed: u64,
    ) -> Scene {
        scene_in(cam, pose, n, noise_px, outlier_frac, seed, [0.0, 1.0, 0.0, 1.0])
    }

    fn cam1000() -> Camera {
        Camera::new(1000, 750, 800.0, 800.0, 499.5, 374.5).unwrap()
    }

    fn params_for(cam: &Camera) -> PnpParams {
        PnpParams::default().scaled_for_image(cam.width, cam.height)
    }

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    fn angle_diff(a: f64, b: f64) -> f64 {
        let d = (a - b).rem_euclid(360.0);
        d.min(360.0 - d)
    }

    fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        let m = a.transpose() * b;
        (((m.trace() - 1.0) / 2.0).clamp(-1.0, 1.0)).acos()
    }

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
    fn a_rejection_never_reads_as_a_value_exceeding_itself() {
        let r = PnpRejection::HighRmse { rmse_px: 20.5712, max_px: 20.5699 };
        assert_eq!(r.to_string(), "inlier RMSE 20.571 px exceeds 20.570 px");
        let r = PnpRejection::Uncertain { std_m: 30.0, max_m: 25.0 };
        assert_eq!(r.to_string(), "position standard deviation 30.00 m exceeds 25.00 m");
    }

    #[test]
    fn look_pose_matches_heading_and_tilt_definitions() {
        for (h, t) in
            [(0.0, 0.0), (90.0, 0.0), (180.0, 30.0), (250.0, 45.0), (359.0, 89.0), (10.0, 90.0)]
        {
            let p = look_pose(h, t, [0.0, 0.0, 40.0]);
            assert!((p.rotation.determinant() - 1.0).abs() < 1e-12);
            assert!(angle_diff(p.heading_deg(), h) < 1e-9, "{h} {t}: {}", p.heading_deg());
            assert!((p.tilt_deg() - t).abs() < 1e-9);
        }
        // Nadir, image top towards north: camera x = east, y = south, z = down.
        let p = look_pose(0.0, 0.0, [0.0, 0.0, 1.0]);
        assert!(
            (p.rotation - Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)).norm()
                < 1e-12
        );
        // The fallback branch: z − y vertical (upside-down camera looking 45° down).
        let r = Matrix3::from_rows(&[
            Vector3::new(-1.0, 0.0, 0.0).transpose(),
            Vector3::new(0.0, (0.5f64).sqrt(), (0.5f64).sqrt()).transpose(),
            Vector3::new(0.0, (0.5f64).sqrt(), -(0.5f64).sqrt()).transpose(),
        ]);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        let p = Pose { rotation: r, translation: Vector3::zeros() };
        assert!(angle_diff(p.heading_deg(), 180.0) < 1e-9, "{}", p.heading_deg());
    }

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

    #[test]
    fn nadir_noise_free_is_exact_at_every_heading() {
        let cam = cam1000();
        for h in [0.0, 90.0, 180.0, 271.0] {
            let truth = look_pose(h, 0.0, [12.0, 34.0, 40.0]);
            for n in [30, 500] {
                let s = scene(&cam, &truth, n, 0.0, 0.0, 1);
                let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
                let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
                assert!(dist(sol.centre_m, truth.centre()) < 1e-3, "{:?}", sol.centre_m);
                assert!(angle_diff(sol.heading_deg, h) < 1e-4, "{}", sol.heading_deg);
                assert!(sol.tilt_deg < 1e-4);
                assert_eq!(sol.inliers.len(), n);
                assert!(sol.rmse_px < 1e-6);
            }
        }
    }

    #[test]
    fn tilted_noisy_scenes_with_outliers_are_recovered() {
        let cam = cam1000();
        let cases = [
            (0.0, 20.0, 300, 0.5, 0.3),
            (180.0, 30.0, 300, 1.0, 0.4),
            (250.0, 45.0, 200, 2.0, 0.5),
            (37.0, 35.0, 500, 1.0, 0.5),
            (123.0, 0.0, 100, 2.0, 0.3),
        ];
        for (k, &(h, t, n, noise, out_frac)) in cases.iter().enumerate() {
            let truth = look_pose(h, t, [-20.0, 7.0, 40.0]);
            let s = scene(&cam, &truth, n, noise, out_frac, 100 + k as u64);
            let p = PnpParams { seed: k as u64, ..params_for(&cam) };
            let out = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
            let sol = out.solved().unwrap_or_else(|| panic!("case {k}: {out:?}"));
            let err = dist(sol.centre_m, truth.centre());
            assert!(err < 1.0, "case {k}: centre error {err} m");
            assert!(angle_diff(sol.heading_deg, h) < 1.0, "case {k}: heading {}", sol.heading_deg);
            assert!((sol.tilt_deg - t).abs() < 1.0, "case {k}: tilt {}", sol.tilt_deg);
            let true_in = s.is_inlier.iter().filter(|&&b| b).count();
            let found_true = sol.inliers.iter().filter(|&&i| s.is_inlier[i]).count();
            assert!(found_true as f64 >= 0.98 * true_in as f64, "case {k}: {found_true}/{true_in}");
            assert!(sol.inliers.len() - found_true <= 3, "case {k}: outliers accepted");
            // The predicted uncertainty covers the error.
            assert!(
                err < 5.0 * sol.position_std_m().max(0.01),
                "case {k}: {err} vs σ {}",
                sol.position_std_m()
            );
        }
    }

    #[test]
    fn brighton_like_camera_with_scaled_threshold() {
        let (cam, _) =
            Camera::from_exif(4000, 2250, Some(3.61), Some(20.0), Some("FC300S")).unwrap();
        let truth = look_pose(212.0, 1.0, [100.0, -50.0, 40.0]);
        let s = scene(&cam, &truth, 400, 4.0, 0.4, 5);
        let p = params_for(&cam);
        assert!((p.threshold_px - 45.0).abs() < 1e-12);
        let out = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
        assert!(dist(sol.centre_m, truth.centre()) < 0.2, "{:?}", sol.centre_m);
        assert!(angle_diff(sol.heading_deg, 212.0) < 0.5);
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
    fn utm_sized_coordinates_give_the_same_fix() {
        let cam = cam1000();
        let truth = look_pose(300.0, 15.0, [0.0, 0.0, 40.0]);
        let s = scene(&cam, &truth, 150, 1.0, 0.3, 21);
        let p = params_for(&cam);
        let local = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        let shifted: Vec<Correspondence> = s
            .corr
            .iter()
            .map(|c| Correspondence {
                world_m: [c.world_m[0] + 587_000.0, c.world_m[1] + 5_187_000.0, 0.0],
                ..*c
            })
            .collect();
        let utm = solve_planar_pnp(&shifted, &cam, &p).unwrap();
        let (a, b) = (local.solved().unwrap(), utm.solved().unwrap());
        let moved = [a.centre_m[0] + 587_000.0, a.centre_m[1] + 5_187_000.0, a.centre_m[2]];
        assert!(dist(moved, b.centre_m) < 1e-4, "{:?} vs {:?}", moved, b.centre_m);
        assert_eq!(a.inliers, b.inliers);
    }

    #[test]
    fn collinear_points_are_untrusted() {
        let cam = cam1000();
        let truth = look_pose(0.0, 0.0, [0.0, 0.0, 40.0]);
        let corr: Vec<Correspondence> = (0..50)
            .map(|i| {
                let w = [-20.0 + i as f64 * 0.8, 3.0, 0.0];
                Correspondence { image_px: truth.project(&cam, w).unwrap(), world_m: w }
            })
            .collect();
        let out = solve_planar_pnp(&corr, &cam, &params_for(&cam)).unwrap();
        assert!(
            matches!(out, PnpOutcome::Untrusted { rejection: PnpRejection::Degenerate { .. }, .. }),
            "{out:?}"
        );
    }

    #[test]
    fn too_few_points_or_inliers_are_untrusted() {
        let cam = cam1000();
        let truth = look_pose(45.0, 20.0, [0.0, 0.0, 40.0]);
        let s = scene(&cam, &truth, 4, 0.5, 0.0, 2);
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        assert_eq!(
            out,
            PnpOutcome::Untrusted {
                rejection: PnpRejection::TooFewCorrespondences { needed: 6, got: 4 },
                best: None
            }
        );
        // Five good points and fifteen outliers: at most five inliers.
        let mut s = scene(&cam, &truth, 5, 0.5, 0.0, 3);
        s.corr.extend(scene(&cam, &truth, 15, 0.0, 1.0, 4).corr);
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        assert!(out.solved().is_none(), "{out:?}");
    }

    #[test]
    fn a_tiny_image_patch_is_untrusted() {
        let cam = cam1000();
        let truth = look_pose(0.0, 30.0, [0.0, 0.0, 40.0]);
        let s = scene_in(&cam, &truth, 100, 1.0, 0.0, 8, [0.5, 0.53, 0.5, 0.53]);
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        match &out {
            PnpOutcome::Untrusted { .. } => {}
            PnpOutcome::Solved(sol) => panic!("tiny patch trusted: {sol:?}"),
        }
    }

    #[test]
    fn mirrored_world_is_not_solved() {
        let cam = cam1000();
        let truth = look_pose(0.0, 10.0, [0.0, 0.0, 40.0]);
        let mut s = scene(&cam, &truth, 100, 0.5, 0.0, 12);
        for c in &mut s.corr {
            c.world_m[1] = -c.world_m[1];
        }
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        assert!(out.solved().is_none(), "{out:?}");
    }

    #[test]
    fn non_planar_points_are_rejected() {
        let cam = cam1000();
        let truth = look_pose(0.0, 0.0, [0.0, 0.0, 40.0]);
        let mut s = scene(&cam, &truth, 60, 0.0, 0.0, 13);
        for (i, c) in s.corr.iter_mut().enumerate() {
            c.world_m[2] = if i % 2 == 0 { 8.0 } else { -8.0 };
        }
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        assert!(
            matches!(out, PnpOutcome::Untrusted { rejection: PnpRejection::NotPlanar { .. }, .. }),
            "{out:?}"
        );
    }

    #[test]
    fn a_plane_at_constant_height_is_handled() {
        let cam = cam1000();
        let truth = look_pose(77.0, 20.0, [0.0, 0.0, 40.0]);
        let mut s = scene(&cam, &truth, 100, 0.0, 0.2, 14);
        for c in &mut s.corr {
            c.world_m[2] += 150.0;
        }
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
        let c = truth.centre();
        assert!(dist(sol.centre_m, [c[0], c[1], c[2] + 150.0]) < 1e-3, "{:?}", sol.centre_m);
    }

    #[test]
    fn high_rmse_is_untrusted() {
        let cam = cam1000();
        let truth = look_pose(0.0, 20.0, [0.0, 0.0, 40.0]);
        let s = scene(&cam, &truth, 200, 3.0, 0.0, 15);
        let p = PnpParams { max_rmse_px: 2.0, ..params_for(&cam) };
        let out = solve_planar_pnp(&s.corr, &cam, &p).unwrap();
        match out {
            PnpOutcome::Untrusted {
                rejection: PnpRejection::HighRmse { rmse_px, .. },
                best: Some(best),
            } => {
                assert!(rmse_px > 3.0 && rmse_px < 5.5, "{rmse_px}");
                assert!(dist(best.centre_m, truth.centre()) < 1.0);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn invalid_input_is_an_error() {
        let cam = cam1000();
        let truth = look_pose(0.0, 0.0, [0.0, 0.0, 40.0]);
        let mut s = scene(&cam, &truth, 20, 0.0, 0.0, 16);
        let p = params_for(&cam);
        for bad in [
            PnpParams { threshold_px: 0.0, ..p },
            PnpParams { threshold_px: f64::NAN, ..p },
            PnpParams { confidence: 1.0, ..p },
            PnpParams { max_iterations: 0, ..p },
            PnpParams { max_iterations: MAX_RANSAC_ITERATIONS + 1, ..p },
            PnpParams { min_iterations: u32::MAX, ..p },
            PnpParams { lm_max_iterations: MAX_LM_ITERATIONS + 1, ..p },
            PnpParams { min_inliers: 3, ..p },
            PnpParams { max_rmse_px: -1.0, ..p },
        ] {
            assert!(solve_planar_pnp(&s.corr, &cam, &bad).is_err(), "{bad:?}");
        }
        let bad_cam = Camera { fx: 0.0, ..cam };
        assert!(solve_planar_pnp(&s.corr, &bad_cam, &p).is_err());
        s.corr[3].world_m[0] = f64::INFINITY;
        assert!(solve_planar_pnp(&s.corr, &cam, &p).is_err());
        assert!(solve_planar_ippe(&s.corr, &cam).is_err());
        assert!(matches!(
            solve_planar_pnp(&[], &cam, &p).unwrap(),
            PnpOutcome::Untrusted { rejection: PnpRejection::TooFewCorrespondences { .. }, .. }
        ));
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

    #[test]
    fn ransac_iteration_count_follows_opencv() {
        assert_eq!(ransac_iterations_needed(0.99, 1.0, 4, 5000), 0);
        // log(0.01) / log(1 − 0.5⁴) = 71.4.
        assert_eq!(ransac_iterations_needed(0.99, 0.5, 4, 5000), 71);
        assert_eq!(ransac_iterations_needed(0.99, 0.5, 2, 5000), 16);
        assert_eq!(ransac_iterations_needed(0.99, 0.0, 4, 5000), 5000);
        assert_eq!(ransac_iterations_needed(0.99, 0.05, 4, 5000), 5000);
    }

    #[test]
    fn outcome_serializes_with_tags() {
        let r = PnpOutcome::Untrusted { rejection: PnpRejection::BehindCamera, best: None };
        let j = serde_json::to_value(&r).unwrap();
        assert_eq!(j["status"], "untrusted");
        assert_eq!(j["rejection"]["kind"], "behind_camera");
        let cam = cam1000();
        let truth = look_pose(0.0, 0.0, [0.0, 0.0, 40.0]);
        let s = scene(&cam, &truth, 20, 0.0, 0.0, 17);
        let out = solve_planar_pnp(&s.corr, &cam, &params_for(&cam)).unwrap();
        let j = serde_json::to_value(&out).unwrap();
        assert_eq!(j["status"], "solved");
        assert_eq!(j["pose"]["rotation"].as_array().map(|a| a.len()), Some(3));
    }

    /// OrthoLoC's demo frame: real oblique intrinsics and pose, synthetic
    /// ground points. Needs the real data folder (fails without it).
    #[test]
    fn ortholoc_demo_pose_is_recovered() {
        let root =
            std::env::var("SKYLOC_DATA").map(std::path::PathBuf::from).unwrap_or_else(|_| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
            });
        let dir = root.join("ortholoc-demo/gt");
        let (Ok(k), Ok(e)) = (
            std::fs::read_to_string(dir.join("urban_residential_intrinsics.json")),
            std::fs::read_to_string(dir.join("urban_residential_extrinsics.json")),
        ) else {
            panic!("ortholoc-demo not found under {} (set SKYLOC_DATA)", root.display());
        };
        let k: serde_json::Value = serde_json::from_str(&k).unwrap();
        let e: serde_json::Value = serde_json::from_str(&e).unwrap();
        let kk = |r: usize, c: usize| k["intrinsics"][r][c].as_f64().unwrap();
        let ee = |r: usize, c: usize| e["pose_w2c"][r][c].as_f64().unwrap();
        let cam = Camera::new(1024, 768, kk(0, 0), kk(1, 1), kk(0, 2), kk(1, 2)).unwrap();
        let r = Matrix3::from_fn(ee);
        // The file's R is orthonormal to ~1e-7; project it onto SO(3).
        let svd = r.svd(true, true);
        let r = svd.u.unwrap() * svd.v_t.unwrap();
        let truth = Pose { rotation: r, translation: Vector3::new(ee(0, 3), ee(1, 3), ee(2, 3)) };
        let c = truth.centre();
        assert!(dist(c, [-61.81, -16.03, 83.17]) < 0.01, "{c:?}");
        assert!((truth.tilt_deg() - 24.7).abs() < 0.1, "{}", truth.tilt_deg());
        let s = scene(&cam, &truth, 300, 1.0, 0.4, 18);
        let out =
            solve_planar_pnp(&s.corr, &cam, &PnpParams { seed: 5, ..params_for(&cam) }).unwrap();
        let sol = out.solved().unwrap_or_else(|| panic!("{out:?}"));
        assert!(dist(sol.centre_m, c) < 0.5, "{:?} vs {c:?}", sol.centre_m);
        assert!(rotation_angle(&sol.pose.rotation, &truth.rotation) < 0.01);
        assert!(angle_diff(sol.heading_deg, truth.heading_deg()) < 0.5);
    }

    #[test]
    fn thresholds_follow_the_coarser_of_photo_size_and_feature_resolution() {
        let p = PnpParams::default();
        let by_size = p.scaled_for_image(4000, 2250);
        assert!((by_size.threshold_px - p.threshold_px * 4.5).abs() < 1e-9);
        // Seen at 1/26 of its size (coarser than 500 px): 26× the thresholds.
        let coarse = p.scaled_for_features(4000, 2250, 26.0);
        assert!((coarse.threshold_px - p.threshold_px * 26.0).abs() < 1e-9);
        assert!((coarse.max_rmse_px - p.max_rmse_px * 26.0).abs() < 1e-9);
        // Seen finer than the paper's 500 px query: never below the size scaling.
        assert_eq!(p.scaled_for_features(4000, 2250, 2.0), by_size);
        assert_eq!(p.scaled_for_features(4000, 2250, f64::NAN), by_size);
        assert_eq!(p.scaled_for_features(4000, 2250, 0.0), by_size);
    }
}

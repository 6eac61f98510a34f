//! A fixed, fully synthetic geometry problem whose answer must be the same
//! natively and in WebAssembly: one query against 8 candidate tiles
//! (descriptors + keypoints), rerank (ADF + affine RANSAC + F_dist), then the
//! pooled planar PnP of the top 5 and the latitude/longitude fix.
//!
//! Included with `#[path]` by `tests/golden_geometry.rs` (native) and
//! `tests/wasm_parity.rs` (wasm32); both compare with
//! `tests/golden/geometry_fix.json`, which the native test writes when
//! `SKYLOC_BLESS=1`.

use skyloc::features::matching::DescriptorSet;
use skyloc::geo::georef::{Crs, GeoTransform, TileGeoref};
use skyloc::geo::projection::{to_utm, LatLon, LocalFrame};
use skyloc::geometry::pnp::Pose;
use skyloc::imagery::camera::Camera;
use skyloc::pipeline::position::{estimate_position, PositionParams};
use skyloc::pipeline::rerank::{rerank, LocalFeatures, RerankParams};
use skyloc::rng::SplitMix64;

pub const DIM: usize = 32;
pub const QUERY_KEYPOINTS: usize = 400;
pub const TILE_KEYPOINTS: usize = 300;
pub const TILES: usize = 8;
pub const QUERY_SIZE: (u32, u32) = (1000, 750);

/// The answer compared across platforms.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct GoldenAnswer {
    /// Reranked tile ids, best first.
    pub order: Vec<usize>,
    /// F_dist of each reranked tile (same order); `None` for +∞.
    pub scores: Vec<Option<f64>>,
    /// RANSAC inlier query-keypoint indices of the top 5.
    pub top5_inliers: Vec<Vec<usize>>,
    pub status: String,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub height_m: f64,
    pub heading_deg: f64,
    pub pnp_inliers: usize,
    pub rmse_px: f64,
    pub covariance_en_m2: [[f64; 2]; 2],
}

fn unit(r: &mut SplitMix64) -> Vec<f32> {
    let mut v: Vec<f32> = (0..DIM).map(|_| (r.next_f64() * 2.0 - 1.0) as f32).collect();
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    v.iter_mut().for_each(|x| *x /= n);
    v
}

/// Builds the problem and solves it with the library.
pub fn solve() -> GoldenAnswer {
    let mut r = SplitMix64::new(20_231_119);
    let origin = LatLon { lat_deg: 46.8426, lon_deg: -91.9940 };
    let u = to_utm(origin).expect("utm");
    // A 4 × 2 grid of 200 m tiles at 0.5 m/px.
    let tiles: Vec<TileGeoref> = (0..TILES)
        .map(|i| TileGeoref {
            name: format!("tile{i}"),
            width: 400,
            height: 400,
            transform: GeoTransform {
                crs: Crs::Utm(u.zone),
                origin_x: u.easting_m + 200.0 * (i % 4) as f64,
                origin_y: u.northing_m - 200.0 * (i / 4) as f64,
                pixel_width: 0.5,
                pixel_height: 0.5,
            },
        })
        .collect();
    let frame = LocalFrame::from_latlon(origin).expect("frame");
    let camera = Camera::from_hfov(QUERY_SIZE.0, QUERY_SIZE.1, 70.0).expect("camera");
    // Camera 120 m above a point inside tile 1, heading 30°, slight tilt.
    let (h, tilt) = (30f64.to_radians(), 5f64.to_radians());
    let centre = [290.0, -110.0, 120.0];
    let down = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let yaw = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), h);
    let pitch = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), tilt);
    let rotation = pitch.matrix() * down * yaw.matrix();
    let pose = Pose::from_centre(rotation, centre);

    let q_desc: Vec<Vec<f32>> = (0..QUERY_KEYPOINTS).map(|_| unit(&mut r)).collect();
    let mut q_kp = vec![[0.0f64; 2]; QUERY_KEYPOINTS];
    let mut tile_data: Vec<(Vec<[f64; 2]>, Vec<f32>)> = vec![(Vec::new(), Vec::new()); TILES];
    // Ground points seen by the camera: each query keypoint sees one tile pixel.
    let mut next_free = 0usize;
    let mut tries = 0usize;
    while next_free < QUERY_KEYPOINTS && tries < 100_000 {
        tries += 1;
        let t = r.below(TILES);
        let px = [r.next_f64() * 399.0, r.next_f64() * 399.0];
        let w = tiles[t].transform.pixel_to_local(&frame, px).expect("lift");
        let Some(q) = pose.project(&camera, [w[0], w[1], 0.0]) else { continue };
        if q[0] < 0.0 || q[1] < 0.0 || q[0] > 999.0 || q[1] > 749.0 {
            continue;
        }
        let noisy = [q[0] + r.next_f64() - 0.5, q[1] + r.next_f64() - 0.5];
        q_kp[next_free] = noisy;
        let d: Vec<f32> =
            q_desc[next_free].iter().map(|v| v + 0.03 * (r.next_f64() as f32 - 0.5)).collect();
        let n = d.iter().map(|x| x * x).sum::<f32>().sqrt();
        tile_data[t].0.push(px);
        tile_data[t].1.extend(d.iter().map(|x| x / n));
        next_free += 1;
    }
    for (kp, desc) in tile_data.iter_mut() {
        while kp.len() < TILE_KEYPOINTS {
            kp.push([r.next_f64() * 399.0, r.next_f64() * 399.0]);
            desc.extend(unit(&mut r));
        }
    }
    let q_flat: Vec<f32> = q_desc.concat();
    let query = LocalFeatures {
        keypoints: &q_kp,
        descriptors: DescriptorSet::new(&q_flat, DIM).expect("query set"),
        image_size: QUERY_SIZE,
    };
    let candidates: Vec<(usize, LocalFeatures)> = tile_data
        .iter()
        .enumerate()
        .map(|(i, (kp, d))| {
            (
                i,
                LocalFeatures {
                    keypoints: kp,
                    descriptors: DescriptorSet::new(d, DIM).expect("tile set"),
                    image_size: (400, 400),
                },
            )
        })
        .collect();
    let ranked = rerank(&query, &candidates, &RerankParams::default()).expect("rerank");
    let fix = estimate_position(&ranked, &tiles, &camera, &PositionParams::default()).expect("fix");
    GoldenAnswer {
        order: ranked.iter().map(|c| c.tile).collect(),
        scores: ranked.iter().map(|c| c.score.is_finite().then_some(c.score)).collect(),
        top5_inliers: ranked
            .iter()
            .take(5)
            .map(|c| c.inliers.iter().map(|p| p.query_kp).collect())
            .collect(),
        status: format!("{:?}", fix.status),
        lat_deg: fix.lat_deg.unwrap_or(f64::NAN),
        lon_deg: fix.lon_deg.unwrap_or(f64::NAN),
        height_m: fix.height_m.unwrap_or(f64::NAN),
        heading_deg: fix.heading_deg.unwrap_or(f64::NAN),
        pnp_inliers: fix.inliers,
        rmse_px: fix.rmse_px.unwrap_or(f64::NAN),
        covariance_en_m2: fix.covariance_en_m2.unwrap_or([[f64::NAN; 2]; 2]),
    }
}

/// Largest relative difference between the floating-point fields of `a` and
/// `b`, or `Err` naming the first discrete field that differs.
pub fn compare(a: &GoldenAnswer, b: &GoldenAnswer) -> Result<f64, String> {
    if a.order != b.order {
        return Err(format!("rerank order {:?} vs {:?}", a.order, b.order));
    }
    if a.top5_inliers != b.top5_inliers {
        return Err("top-5 inlier sets differ".into());
    }
    if a.status != b.status || a.pnp_inliers != b.pnp_inliers {
        return Err(format!(
            "fix {} / {} inliers vs {} / {}",
            a.status, a.pnp_inliers, b.status, b.pnp_inliers
        ));
    }
    let rel = |x: f64, y: f64| {
        if x == y {
            0.0
        } else {
            (x - y).abs() / x.abs().max(y.abs()).max(1e-300)
        }
    };
    let mut worst = 0.0f64;
    for (x, y) in a.scores.iter().zip(&b.scores) {
        match (x, y) {
            (Some(x), Some(y)) => worst = worst.max(rel(*x, *y)),
            (None, None) => {}
            _ => return Err("a score is finite on one side only".into()),
        }
    }
    for (x, y) in [
        (a.lat_deg, b.lat_deg),
        (a.lon_deg, b.lon_deg),
        (a.height_m, b.height_m),
        (a.heading_deg, b.heading_deg),
        (a.rmse_px, b.rmse_px),
        (a.covariance_en_m2[0][0], b.covariance_en_m2[0][0]),
        (a.covariance_en_m2[0][1], b.covariance_en_m2[0][1]),
        (a.covariance_en_m2[1][1], b.covariance_en_m2[1][1]),
    ] {
        worst = worst.max(rel(x, y));
    }
    Ok(worst)
}

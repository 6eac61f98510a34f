//! Per-stage timings of the geometry core on a synthetic rerank workload:
//! one query against 50 candidate tiles of 1024 keypoints each, then one
//! pooled PnP over the top 5. Not a test: it prints medians and ratios.
//!
//! Run: `cargo bench --bench geometry` (optional env: `SKYLOC_BENCH_DIM`,
//! default 128; `SKYLOC_BENCH_RUNS`, default 7).
//!
//! Workload: unit descriptors; for each tile 35 % of the query keypoints
//! reappear (descriptor + noise, position through a random similarity of the
//! tile's own pixels), the rest of the tile's keypoints are unrelated.

use std::time::{Duration, Instant};

use skyloc::features::adf::{adaptive_distance_filter, AdfMode};
use skyloc::features::matching::{nearest_neighbours, DescriptorSet};
use skyloc::geometry::pnp::{solve_planar_pnp, Correspondence, PnpParams};
use skyloc::geometry::ransac::{ransac, RansacParams};
use skyloc::imagery::camera::Camera;
use skyloc::pipeline::rerank::to_frame;
use skyloc::rng::SplitMix64;

const CANDIDATES: usize = 50;
const KEYPOINTS: usize = 1024;
const SHARED_FRACTION: f64 = 0.35;
const QUERY_SIZE: (u32, u32) = (1024, 768);
const TILE_SIZE: (u32, u32) = (500, 500);

struct Tile {
    keypoints: Vec<[f64; 2]>,
    descriptors: Vec<f32>,
}

fn unit(r: &mut SplitMix64, dim: usize) -> Vec<f32> {
    let mut v: Vec<f32> = (0..dim).map(|_| (r.next_f64() * 2.0 - 1.0) as f32).collect();
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    v.iter_mut().for_each(|x| *x /= n);
    v
}

fn workload(dim: usize) -> (Vec<[f64; 2]>, Vec<f32>, Vec<Tile>) {
    let mut r = SplitMix64::new(42);
    let q_kp: Vec<[f64; 2]> = (0..KEYPOINTS)
        .map(|_| [r.next_f64() * f64::from(QUERY_SIZE.0), r.next_f64() * f64::from(QUERY_SIZE.1)])
        .collect();
    let q_desc: Vec<f32> = (0..KEYPOINTS).flat_map(|_| unit(&mut r, dim)).collect();
    let tiles = (0..CANDIDATES)
        .map(|_| {
            let (angle, scale) = (r.next_f64() * std::f64::consts::TAU, 0.4 + 0.2 * r.next_f64());
            let (c, s) = (angle.cos() * scale, angle.sin() * scale);
            let (tx, ty) = (250.0 + 40.0 * r.next_f64(), 250.0 + 40.0 * r.next_f64());
            let mut keypoints = Vec::with_capacity(KEYPOINTS);
            let mut descriptors = Vec::with_capacity(KEYPOINTS * dim);
            for i in 0..KEYPOINTS {
                if r.next_f64() < SHARED_FRACTION {
                    let [x, y] = q_kp[i];
                    let (x, y) = (x - 512.0, y - 384.0);
                    keypoints.push([c * x - s * y + tx, s * x + c * y + ty]);
                    let noisy: Vec<f32> = q_desc[i * dim..(i + 1) * dim]
                        .iter()
                        .map(|v| v + 0.05 * (r.next_f64() as f32 - 0.5))
                        .collect();
                    let n = noisy.iter().map(|x| x * x).sum::<f32>().sqrt();
                    descriptors.extend(noisy.iter().map(|x| x / n));
                } else {
                    keypoints.push([r.next_f64() * 500.0, r.next_f64() * 500.0]);
                    descriptors.extend(unit(&mut r, dim));
                }
            }
            Tile { keypoints, descriptors }
        })
        .collect();
    (q_kp, q_desc, tiles)
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    let dim: usize =
        std::env::var("SKYLOC_BENCH_DIM").ok().and_then(|s| s.parse().ok()).unwrap_or(128);
    let runs: usize =
        std::env::var("SKYLOC_BENCH_RUNS").ok().and_then(|s| s.parse().ok()).unwrap_or(7);
    let (q_kp, q_desc, tiles) = workload(dim);
    let qd = DescriptorSet::new(&q_desc, dim).expect("query descriptors");
    let camera = Camera::from_hfov(QUERY_SIZE.0, QUERY_SIZE.1, 70.0).expect("camera");

    let (mut t_nn, mut t_adf, mut t_ransac, mut t_pnp) = (vec![], vec![], vec![], vec![]);
    let mut t_pnp_adaptive = vec![];
    let mut last_inliers = 0usize;
    for _ in 0..runs {
        let (mut nn_total, mut adf_total, mut ransac_total) =
            (Duration::ZERO, Duration::ZERO, Duration::ZERO);
        let mut pooled: Vec<Correspondence> = Vec::new();
        for (rank, tile) in tiles.iter().enumerate() {
            let td = DescriptorSet::new(&tile.descriptors, dim).expect("tile descriptors");
            let t0 = Instant::now();
            let nn = nearest_neighbours(&qd, &td).expect("nn");
            let t1 = Instant::now();
            let kept = adaptive_distance_filter(&nn, AdfMode::Paper);
            let t2 = Instant::now();
            let src: Vec<[f64; 2]> =
                kept.iter().map(|m| to_frame(QUERY_SIZE, q_kp[m.query])).collect();
            let dst: Vec<[f64; 2]> =
                kept.iter().map(|m| to_frame(TILE_SIZE, tile.keypoints[m.reference])).collect();
            let fit =
                ransac(&src, &dst, &RansacParams { seed: rank as u64, ..RansacParams::default() })
                    .expect("ransac");
            let t3 = Instant::now();
            nn_total += t1 - t0;
            adf_total += t2 - t1;
            ransac_total += t3 - t2;
            if rank < 5 {
                if let Some(fit) = fit {
                    // Lift tile pixels onto a 0.2 m/px ground plane: stands in for the georeference.
                    for &i in &fit.inliers {
                        let m = &kept[i];
                        let [x, y] = tile.keypoints[m.reference];
                        pooled.push(Correspondence {
                            image_px: q_kp[m.query],
                            world_m: [
                                0.2 * (x - 250.0) + 60.0 * rank as f64,
                                -0.2 * (y - 250.0),
                                0.0,
                            ],
                        });
                    }
                }
            }
        }
        let t4 = Instant::now();
        let outcome = solve_planar_pnp(&pooled, &camera, &PnpParams::default()).expect("pnp");
        t_pnp.push(t4.elapsed());
        std::hint::black_box(outcome);
        // OpenCV's adaptive stop instead of the whole sample budget, for the ratio.
        let adaptive = PnpParams { min_iterations: 0, ..PnpParams::default() };
        let t5 = Instant::now();
        std::hint::black_box(solve_planar_pnp(&pooled, &camera, &adaptive).expect("pnp"));
        t_pnp_adaptive.push(t5.elapsed());
        last_inliers = pooled.len();
        t_nn.push(nn_total);
        t_adf.push(adf_total);
        t_ransac.push(ransac_total);
    }
    let total = median(t_nn.clone())
        + median(t_adf.clone())
        + median(t_ransac.clone())
        + median(t_pnp.clone());
    println!("geometry benchmark: {CANDIDATES} candidates × {KEYPOINTS} keypoints, descriptor dim {dim}, {runs} runs (median)");
    println!("  stage                         median ms   share");
    for (name, v) in [
        ("exact mutual NN (50 pairs)", &t_nn),
        ("adaptive distance filter", &t_adf),
        ("affine RANSAC (50 pairs)", &t_ransac),
        ("pooled PnP (top 5)", &t_pnp),
    ] {
        let m = median(v.clone());
        println!(
            "  {name:<28} {:>10.2}   {:>4.1} %",
            ms(m),
            100.0 * m.as_secs_f64() / total.as_secs_f64()
        );
    }
    println!("  {:<28} {:>10.2}", "total", ms(total));
    println!("  pooled PnP correspondences: {last_inliers}");
    let adaptive = median(t_pnp_adaptive);
    println!(
        "  pooled PnP with the adaptive stop (min_iterations 0): {:.2} ms (whole budget / adaptive = {:.1}×)",
        ms(adaptive),
        median(t_pnp).as_secs_f64() / adaptive.as_secs_f64()
    );
}

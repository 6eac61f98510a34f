//! A region bundle at scale: for version-2 bundles of 10³, 10⁴ and 10⁵ tiles
//! (10⁵: a district cut at 100 m), how long each takes to open, how much
//! memory the opened index holds, how long the exact global top-50 search over
//! it takes for one and for six query views, how long the feature blocks of
//! 50 candidates take to read, cold and through the cache, and how long a
//! whole locate of a real photo takes against it. Not a test: it prints
//! medians of `SKYLOC_BENCH_RUNS` (default 5) runs taken in one process.
//!
//! The tiles are synthetic (a grid of UTM tiles with seeded random global
//! descriptors and `SKYLOC_SCALE_KEYPOINTS` keypoints each, default 64): what
//! opening and retrieval cost depends on the index (tile count, global
//! dimension), not on the block contents, which are read only for candidates.
//! They carry the shipped model's identity so that a localizer (and the page)
//! opens them; a photo's locate against them ends not localized (no tile
//! shares consistent matches with it). The bundle is written to a
//! temporary file and removed afterwards. The figures are for timing only:
//! accuracy is measured on real regions (`docs/results.md`).
//!
//! Run: `cargo bench --bench scale` (env: `SKYLOC_SCALE_TILES`, a comma list, default
//! `1000,10000,100000`; `SKYLOC_SCALE_JSON=FILE` writes the figures; `SKYLOC_SCALE_KEEP=DIR` keeps
//! each bundle as `DIR/scale-N.skyb`; `SKYLOC_SCALE_KEYPOINTS`,
//! `SKYLOC_SCALE_GLOBAL_DIM` default 256, `SKYLOC_BENCH_RUNS`, `SKYLOC_MODEL`,
//! `SKYLOC_DATA`). `scripts/scale-bench.sh` runs it and the page's side and
//! writes the table and plot of `docs/benchmarks.md`.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use skyloc::geo::georef::{Crs, GeoTransform, TileGeoref};
use skyloc::geo::projection::UtmZone;
use skyloc::pipeline::retrieval::top_k;
use skyloc::region::bundle::{
    Bundle, BundleLimits, BundleWriter, ModelIdentity, TileInput, TilingInfo,
};
use skyloc::rng::SplitMix64;

/// Local descriptor dimension of the shipped model.
const DESCRIPTOR_DIM: usize = 128;
/// Candidates read per photo (the pipeline's global top-K).
const CANDIDATES: usize = 50;
/// Tile image side in pixels (a 100 m tile at 0.4 m per pixel).
const TILE_PX: u32 = 256;
/// Ground side of one tile, metres.
const TILE_SIDE_M: f64 = 100.0;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Resident set size of this process, MiB (Linux `/proc`; `NaN` elsewhere).
fn rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn unit_vector(rng: &mut SplitMix64, dim: usize) -> Vec<f32> {
    let v: Vec<f32> = (0..dim).map(|_| (rng.next_f64() * 2.0 - 1.0) as f32).collect();
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(f32::MIN_POSITIVE);
    v.into_iter().map(|x| x / norm).collect()
}

/// Tile `i` of a square grid of UTM zone 30N tiles.
fn tile(i: usize, columns: usize, rng: &mut SplitMix64, keypoints: usize, dim: usize) -> TileInput {
    let (row, col) = (i / columns, i % columns);
    let gsd = TILE_SIDE_M / f64::from(TILE_PX);
    let transform = GeoTransform::new(
        Crs::Utm(UtmZone { number: 30, north: true }),
        400_000.0 + col as f64 * TILE_SIDE_M,
        5_700_000.0 - row as f64 * TILE_SIDE_M,
        gsd,
        gsd,
    )
    .expect("a valid transform");
    let georef =
        TileGeoref::new(format!("t{i}"), TILE_PX, TILE_PX, transform).expect("a valid tile");
    let px = f64::from(TILE_PX);
    TileInput {
        region: "synthetic".into(),
        georef,
        network_gsd_m: TILE_SIDE_M / 224.0,
        global: unit_vector(rng, dim),
        keypoints: (0..keypoints).map(|_| [rng.next_f64() * px, rng.next_f64() * px]).collect(),
        scores: (0..keypoints).map(|_| rng.next_f64() as f32).collect(),
        descriptors: (0..keypoints).flat_map(|_| unit_vector(rng, DESCRIPTOR_DIM)).collect(),
        image: Vec::new(),
        image_mime: "image/jpeg".into(),
    }
}

fn write_synthetic(
    path: &Path,
    tiles: usize,
    keypoints: usize,
    dim: usize,
    model: Option<ModelIdentity>,
) -> f64 {
    let start = Instant::now();
    let model = model.unwrap_or_else(|| ModelIdentity {
        sha256: "0".repeat(64),
        name: "synthetic".into(),
        input_size: (224, 224),
        descriptor_dim: DESCRIPTOR_DIM,
        global_dim: dim,
    });
    let tiling = TilingInfo::new(TILE_SIDE_M, 0.0, keypoints);
    let sink = BufWriter::new(File::create(path).expect("create the bundle file"));
    let mut writer = BundleWriter::new(sink, &model, &tiling).expect("a writer");
    let columns = (tiles as f64).sqrt().ceil() as usize;
    let mut rng = SplitMix64::new(7);
    for i in 0..tiles {
        writer.add_tile(&tile(i, columns, &mut rng, keypoints, dim)).expect("add a tile");
    }
    writer.finish().expect("finish the bundle");
    start.elapsed().as_secs_f64()
}

fn time_ms(f: impl FnOnce()) -> f64 {
    let start = Instant::now();
    f();
    start.elapsed().as_secs_f64() * 1e3
}

/// One size's figures.
#[derive(serde::Serialize)]
struct Row {
    tiles: usize,
    file_mib: f64,
    open_ms: f64,
    rss_open_mib: f64,
    rss_after_mib: f64,
    top50_1_view_ms: f64,
    top50_6_views_ms: f64,
    scalar_1_view_ms: f64,
    scalar_6_views_ms: f64,
    candidates_cold_ms: f64,
    candidates_cached_ms: f64,
    locate_ms: Option<f64>,
}

fn main() {
    let sizes: Vec<usize> = std::env::var("SKYLOC_SCALE_TILES")
        .unwrap_or_else(|_| "1000,10000,100000".into())
        .split(',')
        .filter_map(|t| t.trim().parse().ok())
        .collect();
    let keypoints = env_usize("SKYLOC_SCALE_KEYPOINTS", 64);
    let dim = env_usize("SKYLOC_SCALE_GLOBAL_DIM", 256);
    let runs = env_usize("SKYLOC_BENCH_RUNS", 5).max(1);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let model_path = std::env::var("SKYLOC_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("models/skyloc.onnx"));
    let extractor = std::fs::read(&model_path)
        .ok()
        .and_then(|b| skyloc::features::extractor::Extractor::from_onnx_bytes(&b, "skyloc").ok());
    let photo = std::env::var("SKYLOC_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("../shared/data"))
        .join("brighton-beach/images/DJI_0033.JPG");
    let photo = std::fs::read(photo).ok();
    let keep = std::env::var_os("SKYLOC_SCALE_KEEP").map(PathBuf::from);
    let mut rows = Vec::new();
    for &tiles in &sizes {
        let path = match &keep {
            Some(dir) => dir.join(format!("scale-{tiles}.skyb")),
            None => std::env::temp_dir().join(format!("skyloc-scale-{}.skyb", std::process::id())),
        };
        let model = extractor.as_ref().map(|e| e.model().clone());
        let row = measure(
            &path,
            tiles,
            keypoints,
            dim,
            runs,
            model,
            extractor.as_ref(),
            photo.as_deref(),
        );
        if keep.is_none() {
            let _ = std::fs::remove_file(&path);
        }
        rows.push(row);
    }
    if let Ok(out) = std::env::var("SKYLOC_SCALE_JSON") {
        std::fs::write(&out, serde_json::to_string_pretty(&rows).expect("json"))
            .expect("write the rows");
        println!("wrote {out}");
    }
}

/// Writes a synthetic bundle of `tiles` at `path` (with `model`'s identity
/// when given, so that a localizer and the page open it) and measures it.
#[allow(clippy::too_many_arguments)]
fn measure(
    path: &Path,
    tiles: usize,
    keypoints: usize,
    dim: usize,
    runs: usize,
    model: Option<ModelIdentity>,
    extractor: Option<&skyloc::features::extractor::Extractor>,
    photo: Option<&[u8]>,
) -> Row {
    let write_s = write_synthetic(path, tiles, keypoints, dim, model);
    let file_mib = std::fs::metadata(path).map_or(f64::NAN, |m| m.len() as f64 / 1048576.0);
    println!("{tiles} tiles, {keypoints} keypoints each, {dim}-D globals: {file_mib:.0} MiB written in {write_s:.1} s");

    let limits = BundleLimits::default();
    let rss_before = rss_mib();
    let mut opens = Vec::new();
    let mut bundle = None;
    for _ in 0..runs {
        drop(bundle.take());
        opens.push(time_ms(|| bundle = Some(Bundle::open_path(path, &limits).expect("open"))));
    }
    let bundle = bundle.expect("opened");
    let rss_open = rss_mib();

    let mut rng = SplitMix64::new(11);
    let one = vec![unit_vector(&mut rng, dim)];
    let six: Vec<Vec<f32>> = (0..6).map(|_| unit_vector(&mut rng, dim)).collect();
    let search = |views: &[Vec<f32>]| {
        median(
            (0..runs)
                .map(|_| time_ms(|| drop(top_k(views, bundle.globals(), dim, CANDIDATES))))
                .collect(),
        )
    };
    let (one_ms, six_ms) = (search(&one), search(&six));
    let baseline = |views: &[Vec<f32>]| {
        median(
            (0..runs)
                .map(|_| time_ms(|| drop(scalar_top_k(views, bundle.globals(), dim))))
                .collect(),
        )
    };
    let (one_base, six_base) = (baseline(&one), baseline(&six));

    let ids: Vec<usize> = top_k(&six, bundle.globals(), dim, CANDIDATES)
        .expect("top-k")
        .iter()
        .map(|r| r.tile)
        .collect();
    let read_all =
        || time_ms(|| ids.iter().for_each(|&id| drop(bundle.features(id).expect("features"))));
    let (cold_ms, warm_ms) = (read_all(), median((0..runs).map(|_| read_all()).collect()));
    let rss_end = rss_mib();

    println!("  open (index only): median {:.0} ms of {runs}", median(opens.clone()));
    println!("  resident: {rss_before:.0} MiB before open, {rss_open:.0} MiB open, {rss_end:.0} MiB after reads");
    println!(
        "  global top-{CANDIDATES}: {one_ms:.1} ms for 1 view, {six_ms:.1} ms for 6 views (medians)"
    );
    println!(
        "  in-order scalar sums + full sort, same run: {one_base:.1} ms / {six_base:.1} ms (ratio {:.2} / {:.2})",
        one_base / one_ms,
        six_base / six_ms
    );
    println!("  features of {CANDIDATES} candidates: {cold_ms:.1} ms cold, {warm_ms:.2} ms cached (median)");
    let locate_ms = match (extractor, photo) {
        (Some(e), Some(photo)) => Some(locate_ms(e, bundle, photo, runs)),
        _ => None,
    };
    if let Some(ms) = locate_ms {
        println!("  locate DJI_0033 (not localized: synthetic tiles): median {ms:.0} ms");
    }
    Row {
        tiles,
        file_mib,
        open_ms: median(opens),
        rss_open_mib: rss_open,
        rss_after_mib: rss_end,
        top50_1_view_ms: one_ms,
        top50_6_views_ms: six_ms,
        scalar_1_view_ms: one_base,
        scalar_6_views_ms: six_base,
        candidates_cold_ms: cold_ms,
        candidates_cached_ms: warm_ms,
        locate_ms,
    }
}

/// Median wall time of a whole locate of `photo` against `bundle` (every
/// stage: decode, network, retrieval, rerank of the 50 candidates, pose).
fn locate_ms(
    extractor: &skyloc::features::extractor::Extractor,
    bundle: Bundle,
    photo: &[u8],
    runs: usize,
) -> f64 {
    use skyloc::pipeline::localize::{Localizer, LocateOptions, Silent};
    let loc = Localizer::new(extractor.clone(), bundle).expect("a localizer");
    let opts = LocateOptions::default();
    let limits = skyloc::imagery::photo::Limits::default();
    median(
        (0..runs)
            .map(|_| {
                time_ms(|| drop(loc.locate(photo, &limits, &opts, &mut Silent).expect("locate")))
            })
            .collect(),
    )
}

/// The search as a plain loop would write it, for the ratio: each squared
/// distance summed in element order (one dependent chain of additions), every
/// tile sorted. Returns the `CANDIDATES` nearest tile ids.
fn scalar_top_k(views: &[Vec<f32>], tiles: &[f32], dim: usize) -> Vec<usize> {
    let mut all: Vec<(f32, usize)> = tiles
        .chunks_exact(dim)
        .enumerate()
        .map(|(t, row)| {
            let d = views
                .iter()
                .map(|q| q.iter().zip(row).map(|(a, b)| (a - b) * (a - b)).sum::<f32>())
                .fold(f32::INFINITY, f32::min);
            (d, t)
        })
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    all.into_iter().take(CANDIDATES).map(|(_, t)| t).collect()
}

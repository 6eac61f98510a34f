//! Per-stage time of one real photo against the default region bundle, for
//! several settings measured in the same run (medians of `SKYLOC_BENCH_RUNS`,
//! default 5): the default (DJI yaw prior: the recorded yaw's view first),
//! the 8-rotation search a photo without yaw gets, a 4-rotation search, no
//! search (1 view), a 4-rotation search that reranks only the view the
//! global retrieval chose per tile, and the previous rerank defaults (the
//! paper's ADF and F_dist, no tile confirmation), the photo's centre crop
//! only (not described whole), every scale level at once, the tiles'
//! confirmation without the priors (`RerankPrior::Off`: what the default
//! saves for a photo its free RANSAC confirms, and pays for one it does not,
//! e.g. `SKYLOC_BENCH_PHOTO=…/DJI_0019.JPG`), and — when the
//! baseline bundle exists — the default against it (Brighton in 100 m
//! tiles). Not a test: it prints medians.
//!
//! Run: `bash scripts/build-bundle.sh && cargo bench --bench locate`
//! (baseline: `SKYLOC_BRIGHTON_TILE_SIDE_M=100
//! SKYLOC_BUNDLE=$HOME/.cache/skyloc/bundle/default-brighton-100m.skyb bash scripts/build-bundle.sh`;
//! env: `SKYLOC_BUNDLE`, default `$HOME/.cache/skyloc/bundle/default.skyb`;
//! `SKYLOC_BENCH_BASELINE`, default `$HOME/.cache/skyloc/bundle/default-brighton-100m.skyb`;
//! `SKYLOC_BENCH_PHOTO`, default Brighton `DJI_0033.JPG`; `SKYLOC_MODEL`).

use std::path::PathBuf;
use std::time::Instant;

use skyloc::features::extractor::Extractor;
use skyloc::imagery::photo::Limits;
use skyloc::pipeline::localize::{
    Localizer, LocateOptions, Observer, RerankPrior, RotationSearch, StageTimings,
};
use skyloc::region::bundle::{Bundle, BundleLimits};

struct Clock(Instant);

impl Observer for Clock {
    fn now_ms(&mut self) -> f64 {
        self.0.elapsed().as_secs_f64() * 1e3
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let home = std::env::var("HOME").unwrap_or_default();
    let bundle_path = std::env::var("SKYLOC_BUNDLE")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(&home).join(".cache/skyloc/bundle/default.skyb"));
    let baseline_path =
        std::env::var("SKYLOC_BENCH_BASELINE").map(PathBuf::from).unwrap_or_else(|_| {
            PathBuf::from(&home).join(".cache/skyloc/bundle/default-brighton-100m.skyb")
        });
    let model_path = std::env::var("SKYLOC_MODEL")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("models/skyloc.onnx"));
    let data = std::env::var("SKYLOC_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root.join("../shared/data"));
    let photo_path = std::env::var("SKYLOC_BENCH_PHOTO")
        .map(PathBuf::from)
        .unwrap_or_else(|_| data.join("brighton-beach/images/DJI_0033.JPG"));
    let runs: usize =
        std::env::var("SKYLOC_BENCH_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(5);

    let t = Instant::now();
    let model = std::fs::read(&model_path).expect("model");
    let extractor = Extractor::from_onnx_bytes(&model, "skyloc").expect("model loads");
    let model_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let bytes = std::fs::read(&bundle_path)
        .unwrap_or_else(|e| panic!("{}: {e} (run scripts/build-bundle.sh)", bundle_path.display()));
    let bundle = Bundle::from_bytes(&bytes, &BundleLimits::default()).expect("bundle loads");
    let bundle_ms = t.elapsed().as_secs_f64() * 1e3;
    let tiles = bundle.len();
    let baseline = std::fs::read(&baseline_path).ok().map(|b| {
        let bundle = Bundle::from_bytes(&b, &BundleLimits::default()).expect("baseline loads");
        println!("baseline {} ({} tiles)", baseline_path.display(), bundle.len());
        Localizer::new(extractor.clone(), bundle).expect("baseline localizer")
    });
    let loc = Localizer::new(extractor, bundle).expect("localizer");
    let photo = std::fs::read(&photo_path).expect("photo");
    println!("photo {} against {} ({tiles} tiles, {:.1} MB); model load + optimize {model_ms:.0} ms, bundle load + check {bundle_ms:.0} ms; {runs} runs each", photo_path.display(), bundle_path.display(), bytes.len() as f64 / 1e6);
    println!(
        "{:<26} {:>8} {:>9} {:>8} {:>8} {:>7} {:>8}  views  status",
        "setting", "decode", "features", "global", "rerank", "pnp", "total"
    );
    let d = LocateOptions::default;
    let with = |change: &dyn Fn(&mut LocateOptions)| {
        let mut o = d();
        change(&mut o);
        o
    };
    let previous = {
        let mut o = d();
        o.rerank.adf = skyloc::features::adf::AdfMode::Paper;
        o.rerank.score = skyloc::pipeline::rerank::RerankScore::FDist;
        o.trust.min_confirming_tiles = 1;
        o
    };
    let cores = skyloc::parallel::available_threads();
    let mut settings = vec![
        ("default (yaw prior)", &loc, d()),
        ("default, rerank on every core", &loc, with(&|o| o.threads = cores)),
        ("8 rotations (no yaw)", &loc, with(&|o| o.view.rotations = RotationSearch::Steps(8))),
        ("4 rotations", &loc, with(&|o| o.view.rotations = RotationSearch::Steps(4))),
        ("1 view (no search)", &loc, with(&|o| o.view.rotations = RotationSearch::Steps(1))),
        (
            "4 rot., view by global",
            &loc,
            with(&|o| {
                o.view.rotations = RotationSearch::Steps(4);
                o.view.rerank_all_views = false;
            }),
        ),
        ("ADF paper, F_dist, 1 tile", &loc, previous),
        ("centre crop only", &loc, with(&|o| o.view.cover_photo = false)),
        ("every level at once", &loc, with(&|o| o.view.footprint_level_first = false)),
        ("free confirmation only", &loc, with(&|o| o.prior.rerank_prior = RerankPrior::Off)),
    ];
    if let Some(b) = &baseline {
        settings.push(("baseline bundle (100 m)", b, d()));
    }
    let mut totals = Vec::new();
    for (name, loc, opts) in settings {
        let mut t: Vec<StageTimings> = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let r = loc
                .locate(&photo, &Limits::default(), &opts, &mut Clock(Instant::now()))
                .expect("locate");
            t.push(r.timings_ms);
            last = Some(r);
        }
        let m = |f: fn(&StageTimings) -> f64| median(t.iter().map(f).collect());
        let r = last.expect("runs > 0");
        let total = m(|s| s.total);
        totals.push((name, total));
        println!(
            "{name:<26} {:>8.1} {:>9.1} {:>8.2} {:>8.1} {:>7.1} {:>8.1}  {:>5}  {:?}",
            m(|s| s.decode),
            m(|s| s.features),
            m(|s| s.global),
            m(|s| s.rerank),
            m(|s| s.pnp),
            total,
            r.views.len(),
            r.status
        );
    }
    let ratios: Vec<String> =
        totals[1..].iter().map(|(n, t)| format!("{n} {:.2}×", t / totals[0].1)).collect();
    println!("ratios of total time to the default: {}", ratios.join(", "));
}

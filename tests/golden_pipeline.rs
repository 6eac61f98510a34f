//! The golden pipeline problem natively (`tests/common/golden_pipeline.rs`):
//! its answer equals the recorded one (`tests/golden/pipeline_fix.json`), which
//! the browser test compares against too. Rebless after a model change with
//! `SKYLOC_BLESS=1 cargo test --test golden_pipeline`.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/golden_pipeline.rs"]
mod golden_pipeline;

use golden_pipeline::{compare, solve, PipelineAnswer};

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/pipeline_fix.json");

#[test]
fn golden_pipeline_matches_the_recorded_answer() {
    let a = solve();
    if std::env::var_os("SKYLOC_BLESS").is_some() {
        std::fs::write(GOLDEN, serde_json::to_string_pretty(&a).unwrap()).unwrap();
    }
    let text = std::fs::read_to_string(GOLDEN).expect("golden file (run once with SKYLOC_BLESS=1)");
    let want: PipelineAnswer = serde_json::from_str(&text).unwrap();
    // Within `NETWORK_TOLERANCE`, not bit for bit: tract picks its native kernels by CPU
    // (AVX-512, AVX2 + FMA, …), and their summation orders differ.
    let worst = compare(&a, &want).unwrap_or_else(|e| panic!("golden pipeline differs: {e}"));
    println!("golden pipeline: network outputs within {worst:e} of the recording");
    // The yaw prior: the recorded yaw's view alone when it localizes, else both (yaw, yaw + 180°).
    let views = a.report["views"].as_array().unwrap().len();
    assert!(views == 2 || (views == 1 && a.report["status"] == "localized"), "{views} views");
}

//! Native ↔ WebAssembly parity, run in headless Debian Chromium by
//! `cargo test --profile web --target wasm32-unknown-unknown --test wasm_parity`
//! (the runner is set in `.cargo/config.toml`): the golden geometry problem (rerank + pooled PnP) gives
//! the answer the native build recorded.
#![cfg(target_arch = "wasm32")]

#[path = "common/golden_pipeline.rs"]
mod golden_pipeline;
#[path = "common/golden_problem.rs"]
mod golden_problem;

use golden_problem::{compare, solve, GoldenAnswer};
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

/// The wasm32 build must reproduce native bit for bit: the geometry code uses
/// only IEEE-exact operations (`+ − × ÷ sqrt`) and `libm` for the rest, and
/// every random draw comes from `rng::SplitMix64`.
const MAX_RELATIVE_DIFFERENCE: f64 = 0.0;

#[wasm_bindgen_test]
fn rng_stream_matches_native_reference() {
    let mut r = skyloc::rng::SplitMix64::new(0);
    assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
}

#[wasm_bindgen_test]
fn golden_geometry_matches_native() {
    let want: GoldenAnswer =
        serde_json::from_str(include_str!("golden/geometry_fix.json")).unwrap();
    let got = solve();
    let worst = compare(&got, &want).unwrap();
    console_log!("golden geometry: max relative difference wasm vs native = {worst:e}");
    assert!(worst <= MAX_RELATIVE_DIFFERENCE, "wasm differs from native by {worst:e}");
}

/// The whole pipeline in the browser — tract inference of the committed model,
/// bundle building, keypoints, rerank, PnP — gives the native answer: network
/// outputs within `NETWORK_TOLERANCE`, the same status, top-5 and fix.
#[wasm_bindgen_test]
fn golden_pipeline_matches_native() {
    let want: golden_pipeline::PipelineAnswer =
        serde_json::from_str(include_str!("golden/pipeline_fix.json")).unwrap();
    let got = golden_pipeline::solve();
    match golden_pipeline::compare(&got, &want) {
        Ok(worst) => console_log!("golden pipeline: wasm vs native network outputs max |Δ| = {worst:e}; status {} top-5 {}", got.report["status"], got.report["top5"].as_array().map_or(0, |a| a.len())),
        Err(e) => panic!("wasm differs from native: {e}"),
    }
}

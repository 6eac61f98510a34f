//! Native ↔ WebAssembly parity, run by `wasm-pack test --headless --chrome` in
//! Debian Chromium.
#![cfg(target_arch = "wasm32")]

use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

#[wasm_bindgen_test]
fn rng_stream_matches_native_reference() {
    let mut r = skyloc::rng::SplitMix64::new(0);
    assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
}

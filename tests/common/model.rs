//! The committed model for integration tests, read once per test binary.
#![allow(dead_code)]

use std::sync::OnceLock;

use skyloc::features::extractor::Extractor;

/// The bytes of `models/skyloc.onnx`.
pub fn model_bytes() -> &'static [u8] {
    static M: OnceLock<Vec<u8>> = OnceLock::new();
    M.get_or_init(|| {
        std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/models/skyloc.onnx"))
            .expect("models/skyloc.onnx")
    })
}

/// The committed model, loaded.
pub fn extractor() -> Extractor {
    Extractor::from_onnx_bytes(model_bytes(), "skyloc").expect("model loads")
}

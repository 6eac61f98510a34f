//! Where the real data lives for integration tests: `$SKYLOC_DATA`, else
//! `<repo>/../shared/data` (where CI has it). A missing folder fails the
//! test that needs it: real-data tests never pass by skipping.
#![allow(dead_code)]

use std::path::PathBuf;

/// The real data folder (the one holding `brighton-beach/`).
pub fn data_dir() -> PathBuf {
    let candidates = [
        std::env::var_os("SKYLOC_DATA").map(PathBuf::from),
        Some(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data")),
    ];
    candidates.into_iter().flatten().find(|p| p.join("brighton-beach").is_dir()).unwrap_or_else(
        || panic!("real data folder not found: set SKYLOC_DATA or provide <repo>/../shared/data"),
    )
}

/// The bytes of `rel` below [`data_dir`].
pub fn read(rel: &str) -> Vec<u8> {
    let path = data_dir().join(rel);
    std::fs::read(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

//! `cargo +nightly fuzz run bundle` (from the repository root): the bundle
//! reader must return `Ok` or `Err` on every file, never panic. The input is
//! opened as it is (version 2, or any bytes), and sealed with its own SHA-256
//! as a version-1 body so mutations reach the version-1 structure checks
//! (header JSON, offsets, counts) instead of stopping at the checksum. Every
//! tile of a bundle that opens is read.
#![no_main]

use libfuzzer_sys::fuzz_target;
use skyloc::bundle::{seal, Bundle, BundleLimits};

fuzz_target!(|data: &[u8]| {
    let limits = BundleLimits {
        max_bytes: 8 << 20,
        max_index_bytes: 8 << 20,
        max_keypoints_per_tile: 4096,
        cache_bytes: 1 << 20,
        ..BundleLimits::default()
    };
    for bytes in [seal(data), data.to_vec()] {
        if let Ok(b) = Bundle::from_bytes(&bytes, &limits) {
            for id in 0..b.len() {
                if let Ok(f) = b.features(id) {
                    assert_eq!(f.keypoints.len(), b.entry(id).unwrap().keypoints);
                }
                let _ = b.image(id);
            }
        }
    }
});

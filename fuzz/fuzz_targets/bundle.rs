//! `cargo +nightly fuzz run bundle` (from the repository root): the bundle
//! reader must return `Ok` or `Err` on every file, never panic. The input is
//! sealed with its own SHA-256 so mutations reach the structure checks
//! (header JSON, offsets, counts) instead of stopping at the checksum.
#![no_main]

use libfuzzer_sys::fuzz_target;
use skyloc::bundle::{seal, Bundle, BundleLimits};

fuzz_target!(|data: &[u8]| {
    let limits = BundleLimits { max_bytes: 8 << 20, max_keypoints_per_tile: 4096, ..BundleLimits::default() };
    if let Ok(b) = Bundle::from_bytes(&seal(data), &limits) {
        for (id, t) in b.tiles().iter().enumerate() {
            assert_eq!(t.keypoints.len(), t.entry.keypoints);
            assert!(b.image(id).is_some());
        }
    }
    let _ = Bundle::from_bytes(data, &limits);
});

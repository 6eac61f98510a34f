//! `cargo +nightly fuzz run decode_photo` (from the repository root): the
//! photo reader must return `Ok` or `Err` on every byte string, never panic,
//! and never decode past its limits.
#![no_main]

use libfuzzer_sys::fuzz_target;
use skyloc::photo::{decode_photo, parse_dji_xmp, read_metadata, Limits};

fuzz_target!(|data: &[u8]| {
    // Smaller than the defaults so a crafted header cannot make one run slow.
    let limits = Limits {
        max_pixels: 4_000_000,
        max_alloc_bytes: 64 << 20,
        ..Limits::default()
    };
    let metadata = read_metadata(data, &limits);
    let decoded = decode_photo(data, &limits);
    if let (Ok(m), Ok(p)) = (&metadata, &decoded) {
        assert_eq!((m.width, m.height), p.image.dimensions());
        assert!(u64::from(m.width) * u64::from(m.height) <= limits.max_pixels);
    }
    let _ = parse_dji_xmp(data);
});

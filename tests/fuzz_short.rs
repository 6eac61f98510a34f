//! The short fuzz pass on stable Rust: every target of fuzz/targets.rs (the
//! bodies the cargo-fuzz binaries run) gets a seeded, deterministic mutation
//! loop over its corpus in fuzz/corpus/<target>/ plus the crash inputs kept in
//! tests/fuzz_regressions/<target>/, and every kept crash input is replayed.
//!
//! A failure names the target, seed and iteration and writes the input to the
//! temporary folder. Replay one iteration with
//! `SKYLOC_FUZZ_SEED=<seed> SKYLOC_FUZZ_ONLY=<iteration> cargo test --test fuzz_short <target>`;
//! `SKYLOC_FUZZ_ITERS=<n>` changes the iteration count (the default is sized
//! to about a minute per target on a 2-core machine in the dev profile).
#![cfg(not(target_arch = "wasm32"))]

#[path = "../fuzz/targets.rs"]
mod targets;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use skyloc::rng::SplitMix64;

const DEFAULT_SEED: u64 = 0x5EED_F022;

fn env_u64(name: &str) -> Option<u64> {
    std::env::var(name).ok().map(|v| {
        let v = v.trim();
        let parsed = match v.strip_prefix("0x") {
            Some(hex) => u64::from_str_radix(hex, 16),
            None => v.parse(),
        };
        parsed.unwrap_or_else(|_| panic!("{name}={v:?} is not a number"))
    })
}

fn files_in(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut paths: Vec<PathBuf> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && !p.file_name().unwrap().to_string_lossy().starts_with('.'))
        .collect();
    paths.sort();
    paths.into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect()
}

fn corpus_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus").join(target)
}

fn regressions_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions").join(target)
}

// ------------------------------------------------------------- mutator ---

const INTERESTING_U8: [u8; 9] = [0, 1, 0x7F, 0x80, 0xFF, 0x10, 0x20, 0x40, 0xFE];
const INTERESTING_U32: [u32; 12] = [
    0,
    1,
    0x7F,
    0x80,
    0xFF,
    0xFFFF,
    0x7FFF,
    0x8000,
    0x7FFF_FFFF,
    0x8000_0000,
    0xFFFF_FFFF,
    0xFFFF_FFFE,
];
const TOKENS: [&str; 34] = [
    "",
    "0",
    "-0",
    "1",
    "-1",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e309",
    "5e-324",
    "4294967295",
    "4294967296",
    "18446744073709551616",
    "90",
    "-90.0000001",
    "180",
    "180.0000001",
    "0.0",
    "1e-12",
    "\"",
    "\"\"",
    ",",
    "null",
    "true",
    "[]",
    "{}",
    "EPSG:32600",
    "EPSG:4326",
    "LOCAL",
    "\u{feff}",
    "99999999999999999999999999999999999999999",
];

fn pick<'a, T>(rng: &mut SplitMix64, xs: &'a [T]) -> &'a T {
    &xs[rng.below(xs.len())]
}

/// A random range `start..end` of `buf` of at most `max` bytes.
fn range(rng: &mut SplitMix64, len: usize, max: usize) -> (usize, usize) {
    let start = rng.below(len + 1);
    let n = rng.below((len - start).min(max) + 1);
    (start, start + n)
}

fn byte_mutation(rng: &mut SplitMix64, buf: &mut Vec<u8>, corpus: &[Vec<u8>]) {
    let len = buf.len();
    match rng.below(11) {
        0 if len > 0 => {
            let i = rng.below(len);
            buf[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            buf[i] = rng.next_u64() as u8;
        }
        2 if len > 0 => {
            let i = rng.below(len);
            buf[i] = *pick(rng, &INTERESTING_U8);
        }
        3 if len >= 2 => {
            let i = rng.below(len - 1);
            let v = *pick(rng, &INTERESTING_U32) as u16;
            let b = if rng.below(2) == 0 { v.to_le_bytes() } else { v.to_be_bytes() };
            buf[i..i + 2].copy_from_slice(&b);
        }
        4 if len >= 4 => {
            let i = rng.below(len - 3);
            let v = match rng.below(3) {
                0 => *pick(rng, &INTERESTING_U32),
                1 => (len as u32).wrapping_add(rng.below(16) as u32).wrapping_sub(8),
                _ => rng.next_u64() as u32,
            };
            let b = if rng.below(2) == 0 { v.to_le_bytes() } else { v.to_be_bytes() };
            buf[i..i + 4].copy_from_slice(&b);
        }
        5 => {
            let (s, e) = range(rng, len, 64);
            buf.drain(s..e);
        }
        6 => {
            let at = rng.below(len + 1);
            let n = 1 + rng.below(32);
            let fill: Vec<u8> = match rng.below(3) {
                0 => vec![*pick(rng, &INTERESTING_U8); n],
                _ => (0..n).map(|_| rng.next_u64() as u8).collect(),
            };
            buf.splice(at..at, fill);
        }
        7 if len > 0 => {
            let (s, e) = range(rng, len, 256);
            let chunk = buf[s..e].to_vec();
            let at = rng.below(len + 1);
            buf.splice(at..at, chunk);
        }
        8 => {
            let other = pick(rng, corpus);
            let (a, b) = (rng.below(len + 1), rng.below(other.len() + 1));
            buf.truncate(a);
            buf.extend_from_slice(&other[b..]);
        }
        9 => {
            let other = pick(rng, corpus);
            let (s, e) = range(rng, other.len(), 512);
            let at = rng.below(len + 1);
            let end = (at + (e - s)).min(len);
            buf.splice(at..end, other[s..e].iter().copied());
        }
        _ => {
            let at = rng.below(len + 1);
            buf.truncate(at);
        }
    }
}

fn is_separator(b: u8) -> bool {
    matches!(b, b',' | b':' | b' ' | b'\t' | b'\n' | b'\r' | b'{' | b'}' | b'[' | b']' | b'"' | 0)
}

/// Byte ranges of the fields of `buf`: runs between separators.
fn fields(buf: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &b) in buf.iter().enumerate() {
        match (is_separator(b), start) {
            (false, None) => start = Some(i),
            (true, Some(s)) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, buf.len()));
    }
    out
}

fn lines(buf: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut s = 0;
    for (i, &b) in buf.iter().enumerate() {
        if b == b'\n' {
            out.push((s, i + 1));
            s = i + 1;
        }
    }
    if s < buf.len() {
        out.push((s, buf.len()));
    }
    out
}

fn text_mutation(rng: &mut SplitMix64, buf: &mut Vec<u8>, corpus: &[Vec<u8>]) {
    let fs = fields(buf);
    let ls = lines(buf);
    match rng.below(8) {
        0 | 1 if !fs.is_empty() => {
            let (s, e) = *pick(rng, &fs);
            buf.splice(s..e, pick(rng, &TOKENS).bytes());
        }
        2 if !fs.is_empty() => {
            // A number nudged: digits changed, sign flipped, exponent or digits added.
            let (s, e) = *pick(rng, &fs);
            let field = String::from_utf8_lossy(&buf[s..e]).into_owned();
            let new = match rng.below(5) {
                0 => format!("-{field}"),
                1 => format!("{field}e{}", rng.below(40) as i32 - 20),
                2 => format!("{field}{}", rng.below(1000)),
                3 => field.replacen('.', "", 1),
                _ => field.chars().rev().collect(),
            };
            buf.splice(s..e, new.bytes());
        }
        3 if !ls.is_empty() => {
            let (s, e) = *pick(rng, &ls);
            buf.drain(s..e);
        }
        4 if !ls.is_empty() => {
            let (s, e) = *pick(rng, &ls);
            let line = buf[s..e].to_vec();
            let (at, _) = *pick(rng, &ls);
            buf.splice(at..at, line);
        }
        5 if ls.len() >= 2 => {
            let a = rng.below(ls.len());
            let b = rng.below(ls.len());
            let (a, b) = (ls[a.min(b)], ls[a.max(b)]);
            if a != b {
                let mut out = buf[..a.0].to_vec();
                out.extend_from_slice(&buf[b.0..b.1]);
                out.extend_from_slice(&buf[a.1..b.0]);
                out.extend_from_slice(&buf[a.0..a.1]);
                out.extend_from_slice(&buf[b.1..]);
                *buf = out;
            }
        }
        6 if !fs.is_empty() => {
            // A field of another corpus file in place of this one.
            let other = pick(rng, corpus);
            let ofs = fields(other);
            if !ofs.is_empty() {
                let (s, e) = *pick(rng, &fs);
                let (os, oe) = *pick(rng, &ofs);
                buf.splice(s..e, other[os..oe].iter().copied());
            }
        }
        _ => {
            let sep = *pick(
                rng,
                &[b",".as_slice(), b"\n", b" ", b"\"", b":", b"{", b"}", b"\0", b"\r\n"],
            );
            let at = rng.below(buf.len() + 1);
            buf.splice(at..at, sep.iter().copied());
        }
    }
}

/// The input of iteration `iter` of the pass seeded `seed`: a corpus file
/// (half of the time one of the first `seeds`, the synthetic seeds that reach
/// deepest) with one to four stacked mutations. Depends only on its arguments.
fn input(seed: u64, iter: u64, corpus: &[Vec<u8>], seeds: usize, text: bool) -> Vec<u8> {
    let mut rng = SplitMix64::new(seed ^ iter.wrapping_mul(0xA24B_AED4_963E_E407));
    let mut buf = match rng.below(2) {
        0 => corpus[rng.below(seeds)].clone(),
        _ => pick(&mut rng, corpus).clone(),
    };
    for _ in 0..1 + rng.below(4) {
        if text && rng.below(3) != 0 {
            text_mutation(&mut rng, &mut buf, corpus);
        } else {
            byte_mutation(&mut rng, &mut buf, corpus);
        }
    }
    buf.truncate(1 << 16);
    buf
}

// ---------------------------------------------------------------- pass ---

fn target_fn(name: &str) -> fn(&[u8]) {
    targets::TARGETS.iter().find(|(n, _)| *n == name).unwrap().1
}

/// Runs `iters` mutated inputs through `target`; panics naming the first
/// failing iteration.
fn short_pass(target: &str, iters: u64, text: bool) {
    let f = target_fn(target);
    let is_seed = |p: &PathBuf| p.file_name().unwrap().to_string_lossy().starts_with("seed_");
    let (mut files, found): (Vec<_>, Vec<_>) =
        files_in(&corpus_dir(target)).into_iter().partition(|(p, _)| is_seed(p));
    let seeds = files.len();
    assert!(seeds > 0, "no seed_* files for {target} in {}", corpus_dir(target).display());
    files.extend(found);
    files.extend(files_in(&regressions_dir(target)));
    let corpus: Vec<Vec<u8>> = files.into_iter().map(|(_, b)| b).collect();
    let seed = env_u64("SKYLOC_FUZZ_SEED").unwrap_or(DEFAULT_SEED);
    let iters = env_u64("SKYLOC_FUZZ_ITERS").unwrap_or(iters);
    let only = env_u64("SKYLOC_FUZZ_ONLY");
    let start = Instant::now();
    let (mut slowest, mut slowest_iter) = (Duration::ZERO, 0);
    for iter in only.map_or(0..iters, |i| i..i + 1) {
        let data = input(seed, iter, &corpus, seeds, text);
        let t0 = Instant::now();
        if catch_unwind(AssertUnwindSafe(|| f(&data))).is_err() {
            let path =
                std::env::temp_dir().join(format!("skyloc-fuzz-{target}-{seed:#x}-{iter}.bin"));
            std::fs::write(&path, &data).unwrap();
            panic!(
                "fuzz target {target} failed at seed {seed:#x} iteration {iter} ({} bytes, written to {}); \
                 replay: SKYLOC_FUZZ_SEED={seed:#x} SKYLOC_FUZZ_ONLY={iter} cargo test --test fuzz_short {target}",
                data.len(),
                path.display()
            );
        }
        if t0.elapsed() > slowest {
            (slowest, slowest_iter) = (t0.elapsed(), iter);
        }
    }
    eprintln!(
        "fuzz_short {target}: {iters} inputs in {:.1} s (slowest: iteration {slowest_iter}, {:.1} ms)",
        start.elapsed().as_secs_f64(),
        slowest.as_secs_f64() * 1e3
    );
}

#[test]
fn photo() {
    short_pass("photo", 2_200_000, false);
}

#[test]
fn bundle() {
    short_pass("bundle", 2_700_000, true);
}

#[test]
fn geotiff() {
    short_pass("geotiff", 2_800_000, false);
}

#[test]
fn world_file() {
    short_pass("world_file", 4_800_000, true);
}

#[test]
fn sidecar_json() {
    short_pass("sidecar_json", 9_800_000, true);
}

#[test]
fn map_index() {
    short_pass("map_index", 3_900_000, true);
}

#[test]
fn reference_image() {
    short_pass("reference_image", 4_500_000, false);
}

/// Every kept crash input (tests/fuzz_regressions/<target>/) runs clean.
#[test]
fn regressions_replay() {
    let mut n = 0;
    for (target, f) in targets::TARGETS {
        for (path, bytes) in files_in(&regressions_dir(target)) {
            let ok = catch_unwind(AssertUnwindSafe(|| f(&bytes))).is_ok();
            assert!(ok, "{target}: {} fails again", path.display());
            n += 1;
        }
    }
    eprintln!("fuzz regressions: {n} inputs replayed");
}

/// The corpus stays small: each file at most 16 KiB, all together at most 1 MiB.
#[test]
fn corpus_is_small() {
    let mut total = 0;
    for (target, _) in targets::TARGETS {
        let files = files_in(&corpus_dir(target));
        assert!(!files.is_empty(), "{target} has no corpus");
        for (path, bytes) in files {
            assert!(bytes.len() <= 16 << 10, "{} is {} bytes", path.display(), bytes.len());
            total += bytes.len();
        }
    }
    assert!(total <= 1 << 20, "the corpus holds {total} bytes");
}

/// The seeds reach past the first checks of their parsers (so that the
/// mutations explore the deep parts): the rich ones parse `Ok` with the
/// fields they were made to carry.
#[test]
fn seeds_reach_deep() {
    use skyloc::geo::georef::{self, Crs};
    use skyloc::imagery::photo;
    let seed = |target: &str, name: &str| {
        std::fs::read(corpus_dir(target).join(format!("seed_{name}")))
            .unwrap_or_else(|e| panic!("{target}/seed_{name}: {e}"))
    };
    let limits = targets::PHOTO_LIMITS;
    let m =
        photo::decode_photo(&seed("photo", "jpeg_exif_gps_dji_xmp.jpg"), &limits).unwrap().metadata;
    assert!(m.gps.is_some_and(|g| g.altitude_m.is_some()) && m.focal_length_mm.is_some(), "{m:?}");
    assert!(m.dji.is_some_and(|d| d.dewarp_data.is_some() && d.gimbal_yaw_deg.is_some()), "{m:?}");
    assert!(m.make.is_some() && m.model.is_some() && m.datetime_original.is_some(), "{m:?}");
    let m = photo::decode_photo(&seed("photo", "jpeg_exif_be_orientation6.jpg"), &limits).unwrap();
    assert_eq!((m.metadata.orientation, m.image.dimensions()), (6, (20, 12)));
    let m = photo::decode_photo(&seed("photo", "png_exif_xmp.png"), &limits).unwrap().metadata;
    assert!(m.gps.is_some() && m.dji.is_some() && m.orientation == 3, "{m:?}");
    assert!(photo::decode_photo(&seed("photo", "png_rgba16.png"), &limits).is_ok());
    assert!(photo::read_metadata(&seed("photo", "jpeg_sof2_header.jpg"), &limits).is_ok());

    let limits = skyloc::region::bundle::BundleLimits::default();
    for name in ["two_tiles.body", "multiscale.body", "empty.body"] {
        let b = skyloc::region::bundle::Bundle::from_bytes(
            &skyloc::region::bundle::seal(&seed("bundle", name)),
            &limits,
        );
        assert!(b.is_ok(), "{name}: {:?}", b.err());
    }

    for name in [
        "utm15_le.tif",
        "utm33s_point_be.tif",
        "wgs84_nodata.tif",
        "webmercator_matrix.tif",
        "rgb_with_mask.tif",
    ] {
        let bytes = seed("geotiff", name);
        let g = georef::parse_geotiff(&bytes);
        assert!(g.is_ok(), "{name}: {:?}", g.err());
    }
    let g = georef::parse_geotiff(&seed("geotiff", "wgs84_nodata.tif")).unwrap();
    assert_eq!(g.nodata.map(|n| n.value), Some(0.0));
    assert!(georef::tiff_has_mask_image(&seed("geotiff", "rgb_with_mask.tif")).unwrap());
    let local = seed("geotiff", "local_metric_tagged_4326_jpeg_nodata.tif");
    assert!(georef::parse_geotiff(&local).is_err());
    let g = georef::parse_geotiff_with(&local, Some(Crs::LocalMetric)).unwrap();
    assert!(g.nodata.is_some_and(|n| n.lossy && n.value.is_nan()), "{g:?}");

    for name in [
        "utm.pgw_prj",
        "wgs84.jgw_prj",
        "webmerc_crlf.tfw_prj",
        "utm_wkt1.wld_prj",
        "local.wld_prj",
    ] {
        let bytes = seed("world_file", name);
        let i = bytes.iter().position(|&b| b == 0).unwrap();
        let (wld, prj) = (
            std::str::from_utf8(&bytes[..i]).unwrap(),
            std::str::from_utf8(&bytes[i + 1..]).unwrap(),
        );
        let crs = georef::parse_prj(prj.lines().next().unwrap_or(prj))
            .or_else(|_| georef::parse_prj(prj));
        let crs = crs.unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(georef::parse_world_file(wld, crs).is_ok(), "{name}");
    }

    for name in [
        "skyloc_utm.json",
        "skyloc_wgs84_nosize.json",
        "skyloc_local_null_size.json",
        "brighton.json",
        "webmerc.json",
    ] {
        let s = georef::parse_sidecar(std::str::from_utf8(&seed("sidecar_json", name)).unwrap());
        assert!(s.is_ok(), "{name}: {:?}", s.err());
    }

    let text = |name: &str| String::from_utf8(seed("map_index", name)).unwrap();
    let i =
        georef::parse_map_csv_index(&text("map.csv"), |n| (n != "absent.png").then_some((100, 80)))
            .unwrap();
    assert_eq!((i.tiles.len(), i.missing.len()), (2, 1));
    assert_eq!(
        georef::parse_map_csv_index(&text("map_available_sizes.csv"), |_| None)
            .unwrap()
            .tiles
            .len(),
        2
    );
    assert_eq!(
        georef::parse_map_csv_index(&text("short_columns.csv"), |_| None).unwrap().tiles.len(),
        2
    );
    assert_eq!(
        georef::parse_map_metadata_txt(&text("map_metadata.txt"), |_| Some((9, 9)))
            .unwrap()
            .tiles
            .len(),
        2
    );

    for (name, masked) in [
        ("rgba_transparent.png", true),
        ("rgb.jpg", false),
        ("rgb_nodata0.tif", true),
        ("gray16_nodata_be.tif", true),
        ("rgba_nodata255.tif", false),
    ] {
        let r =
            skyloc::region::reference::decode_reference_image(&seed("reference_image", name), name);
        let (_, mask) = r.unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(mask.is_some(), masked, "{name}");
    }
    let e = skyloc::region::reference::decode_reference_image(
        &seed("reference_image", "rgb_with_mask.tif"),
        "m",
    );
    assert_eq!(e.unwrap_err().kind(), skyloc::ErrorKind::Unsupported);
}

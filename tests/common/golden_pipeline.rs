//! The golden pipeline problem shared by the native test (`golden_pipeline.rs`)
//! and the browser test (`wasm_parity.rs`): the committed model, a bundle of
//! the Brighton orthophoto (4 tiles) built in memory, and the Brighton photo
//! DJI_0033 localized against it with the default options.
//!
//! The inputs are compiled in from `<repo>/../shared/data` (the browser test
//! cannot read files); a missing data folder fails the build of the test.
#![allow(dead_code)]

use skyloc::features::extractor::Extractor;
use skyloc::geo::georef::{parse_sidecar_json, TileGeoref};
use skyloc::imagery::photo::Limits;
use skyloc::pipeline::localize::{Localizer, LocateOptions, Silent};
use skyloc::region::bundle::{write_bundle, Bundle, BundleLimits, TilingInfo};
use skyloc::region::reference::{decode_reference_image, describe_reference_image};

const MODEL: &[u8] = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/models/skyloc.onnx"));
const ORTHO: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/brighton-beach/reference/orthophoto.png"
));
const ORTHO_GEOREF: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/brighton-beach/reference/orthophoto_georef.json"
));
const PHOTO: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/brighton-beach/images/DJI_0033.JPG"
));

/// Network outputs (global descriptor values, keypoint pixels) are compared
/// within this, absolute per value. tract chooses its kernels by target and
/// CPU (wasm32 SIMD, x86-64 AVX-512 or AVX2 + FMA), and their summation orders
/// differ: the recording made with AVX-512 and a run with AVX2 + FMA differed
/// by 2.8e-6, and this bound is 35 times that.
pub const NETWORK_TOLERANCE: f64 = 1e-4;

/// Inlier and correspondence counts may differ by this share (at least
/// [`MIN_COUNT_SLACK`]): network outputs within [`NETWORK_TOLERANCE`] can move
/// a match across a ratio or RANSAC threshold.
pub const COUNT_TOLERANCE: f64 = 0.02;

/// The smallest count difference allowed by [`COUNT_TOLERANCE`].
pub const MIN_COUNT_SLACK: f64 = 2.0;

/// A localized position agrees within this, metres on the ground: one match
/// more or less among hundreds of PnP inliers moves the fix by millimetres.
pub const POSITION_TOLERANCE_M: f64 = 0.05;

/// Metres per degree of latitude, for [`POSITION_TOLERANCE_M`]; a degree of
/// longitude is shorter away from the equator, so the check is stricter there.
const METRES_PER_DEGREE: f64 = 111_320.0;

/// What the problem produces.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct PipelineAnswer {
    /// Global descriptor of tile 0.
    pub tile0_global: Vec<f32>,
    /// First 32 keypoints of tile 0, tile pixels.
    pub tile0_keypoints: Vec<[f64; 2]>,
    /// The report, as JSON (timings are 0: no clock).
    pub report: serde_json::Value,
}

pub fn solve() -> PipelineAnswer {
    let ex = Extractor::from_onnx_bytes(MODEL, "skyloc").unwrap();
    let (img, nodata) = decode_reference_image(ORTHO, "orthophoto.png").unwrap();
    let t = parse_sidecar_json(ORTHO_GEOREF).unwrap();
    let georef = TileGeoref::new("orthophoto", img.width(), img.height(), t).unwrap();
    let tiling = TilingInfo::new(100.0, 0.5, 512);
    let records = describe_reference_image(
        &ex,
        &img,
        nodata.as_ref(),
        &georef,
        "brighton-beach",
        "orthophoto",
        &tiling,
    )
    .unwrap();
    let tile0_global = records[0].global.clone();
    let tile0_keypoints = records[0].keypoints.iter().take(32).copied().collect();
    let bytes = write_bundle(ex.model(), &tiling, &records).unwrap();
    let loc =
        Localizer::new(ex, Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap()).unwrap();
    let r = loc.locate(PHOTO, &Limits::default(), &LocateOptions::default(), &mut Silent).unwrap();
    PipelineAnswer { tile0_global, tile0_keypoints, report: serde_json::to_value(&r).unwrap() }
}

/// Differences that matter between two answers, or `Err` naming the first
/// that is out of tolerance: network outputs within [`NETWORK_TOLERANCE`];
/// the same status, reason and top-5 tiles; inlier and correspondence counts
/// within [`COUNT_TOLERANCE`]; a localized fix within
/// [`POSITION_TOLERANCE_M`]. Returns the largest network difference.
pub fn compare(got: &PipelineAnswer, want: &PipelineAnswer) -> Result<f64, String> {
    let mut worst = 0.0f64;
    for (a, b) in got.tile0_global.iter().zip(&want.tile0_global) {
        worst = worst.max(f64::from((a - b).abs()));
    }
    for (a, b) in got.tile0_keypoints.iter().zip(&want.tile0_keypoints) {
        worst = worst.max((a[0] - b[0]).abs()).max((a[1] - b[1]).abs());
    }
    if worst > NETWORK_TOLERANCE || got.tile0_global.len() != want.tile0_global.len() {
        return Err(format!("network outputs differ by {worst:e}"));
    }
    let (g, w) = (&got.report, &want.report);
    for key in ["status", "reason"] {
        if g[key] != w[key] {
            return Err(format!("{key}: {} vs {}", g[key], w[key]));
        }
    }
    for key in ["inliers", "correspondences"] {
        match (g[key].as_f64(), w[key].as_f64()) {
            (Some(a), Some(b)) if (a - b).abs() <= (COUNT_TOLERANCE * b).max(MIN_COUNT_SLACK) => {}
            _ if g[key] == w[key] => {}
            _ => return Err(format!("{key}: {} vs {}", g[key], w[key])),
        }
    }
    let ids = |v: &serde_json::Value| {
        v["top5"].as_array().map(|a| a.iter().map(|c| c["tile_id"].clone()).collect::<Vec<_>>())
    };
    if ids(g) != ids(w) {
        return Err(format!("top-5 differ: {:?} vs {:?}", ids(g), ids(w)));
    }
    for key in ["lat", "lon"] {
        if let (Some(a), Some(b)) = (g[key].as_f64(), w[key].as_f64()) {
            if (a - b).abs() * METRES_PER_DEGREE > POSITION_TOLERANCE_M {
                return Err(format!("{key}: {a} vs {b}"));
            }
        } else if g[key] != w[key] {
            return Err(format!("{key}: {} vs {}", g[key], w[key]));
        }
    }
    Ok(worst)
}

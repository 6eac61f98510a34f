//! Oracle bridge for tests/oracle/test_keypoints.py: reads one JSON object on
//! stdin, runs skyloc's keypoint detection on it and prints one JSON object.
//!
//! Input: `{"op": "detect" | "soft", "data": [C·h·w values], "channels",
//! "height", "width", ...}`
//! * `detect`: optional `max_keypoints` (default 0 = all), `edge_ratio`,
//!   `stride`, `offset`, `input_size` and `original_size` (`[w, h]`, default
//!   `[4·w, 4·h]` for both) → `{"positions": [[x, y], ...], "scores",
//!   "descriptors": [[...], ...], "dim"}`
//! * `soft`: → `{"score": [h·w values]}`
//!
//! Errors are reported as `{"error": "...", "kind": "..."}` with exit status 0
//! so the test can assert on them.

use serde::Deserialize;
use serde_json::{json, Value};
use skyloc::features::keypoints::{
    detect, soft_detection_score, DenseMap, DetectParams, MapGeometry,
};

#[derive(Deserialize)]
struct Request {
    op: String,
    data: Vec<f32>,
    channels: usize,
    height: usize,
    width: usize,
    max_keypoints: Option<usize>,
    edge_ratio: Option<f64>,
    stride: Option<f64>,
    offset: Option<f64>,
    input_size: Option<(u32, u32)>,
    original_size: Option<(u32, u32)>,
}

fn run(req: &Request) -> skyloc::Result<Value> {
    let map = DenseMap::new(&req.data, req.channels, req.height, req.width)?;
    match req.op.as_str() {
        "detect" => {
            let d = DetectParams::default();
            let params = DetectParams {
                max_keypoints: req.max_keypoints.unwrap_or(0),
                edge_ratio: req.edge_ratio.unwrap_or(d.edge_ratio),
                geometry: MapGeometry {
                    stride: req.stride.unwrap_or(d.geometry.stride),
                    offset: req.offset.unwrap_or(d.geometry.offset),
                },
            };
            let fallback = (
                u32::try_from(req.width.saturating_mul(4)).unwrap_or(u32::MAX),
                u32::try_from(req.height.saturating_mul(4)).unwrap_or(u32::MAX),
            );
            let input = req.input_size.unwrap_or(fallback);
            let original = req.original_size.unwrap_or(input);
            let kps = detect(&map, &params, input, original)?;
            let rows: Vec<&[f32]> = kps.descriptors.chunks(kps.dim.max(1)).collect();
            Ok(json!({
                "positions": kps.positions,
                "scores": kps.scores,
                "descriptors": rows,
                "dim": kps.dim,
            }))
        }
        "soft" => Ok(json!({ "score": soft_detection_score(&map) })),
        other => Err(skyloc::Error::bad_input("op", format!("unknown op {other:?}"))),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    skyloc_tools::oracle_io::serve::<Request>(run)
}

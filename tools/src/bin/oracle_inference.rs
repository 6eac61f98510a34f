//! Oracle bridge for tests/oracle/test_inference.py: reads one JSON object on
//! stdin, runs skyloc's network-input preprocessing and prints one JSON object.
//!
//! Input: `{"rgb_path": "raw.rgb", "width": W0, "height": H0, "out_width": W,
//! "out_height": H, "mean": [3]?, "std": [3]?}` where the file holds
//! `W0·H0·3` bytes, HWC, RGB. Output: `{"data": [3·H·W floats, CHW],
//! "box_factor": [kx, ky], "used_source_size": [w, h]}`.
//!
//! Errors are reported as `{"error": "...", "kind": "..."}` with exit status 0.

use serde::Deserialize;
use serde_json::{json, Value};
use skyloc::features::inference::{preprocess, Normalization, ResizePlan};

#[derive(Deserialize)]
struct Request {
    rgb_path: String,
    width: u32,
    height: u32,
    out_width: u32,
    out_height: u32,
    mean: Option<[f32; 3]>,
    std: Option<[f32; 3]>,
}

fn run(req: &Request) -> skyloc::Result<Value> {
    let bytes = std::fs::read(&req.rgb_path).map_err(|e| skyloc::Error::io(&req.rgb_path, &e))?;
    let image = image::RgbImage::from_raw(req.width, req.height, bytes).ok_or_else(|| {
        skyloc::Error::bad_input("rgb_path", "byte count is not width × height × 3")
    })?;
    let d = Normalization::default();
    let norm = Normalization { mean: req.mean.unwrap_or(d.mean), std: req.std.unwrap_or(d.std) };
    let size = (req.out_width, req.out_height);
    let plan = ResizePlan::new(image.dimensions(), size)?;
    let data = preprocess(&image, size, &norm)?;
    Ok(json!({
        "data": data,
        "box_factor": [plan.box_factor.0, plan.box_factor.1],
        "used_source_size": [plan.used_source_size().0, plan.used_source_size().1],
    }))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    skyloc_tools::oracle_io::serve::<Request>(run)
}

//! Oracle driver for `tests/oracle/test_lens.py`: reads one JSON object on
//! stdin, runs skyloc's lens model, prints one JSON object on stdout.
//!
//! Input: `{"camera": {width, height, fx, fy, cx, cy}, "distortion": [k1, k2,
//! p1, p2[, k3[, k4, k5, k6]]], "ideal_px": [[x, y], ...], "raw_px": [[x, y], ...]}`.
//!
//! Output: `{"raw_of_ideal": [[x, y] | null, ...], "ideal_of_raw": [[x, y] |
//! null, ...]}`, or `{"error": "...", "kind": "bad_input" | ...}` when the
//! lens is refused.

use std::io::Read;

use skyloc::imagery::camera::Camera;
use skyloc::imagery::lens::{Distortion, Lens};

#[derive(serde::Deserialize)]
struct Input {
    camera: Camera,
    distortion: Vec<f64>,
    #[serde(default)]
    ideal_px: Vec<[f64; 2]>,
    #[serde(default)]
    raw_px: Vec<[f64; 2]>,
}

fn run() -> Result<serde_json::Value, String> {
    let mut text = String::new();
    std::io::stdin().read_to_string(&mut text).map_err(|e| e.to_string())?;
    let input: Input = serde_json::from_str(&text).map_err(|e| format!("bad input JSON: {e}"))?;
    let lens =
        match Distortion::from_opencv(&input.distortion).and_then(|d| Lens::new(input.camera, d)) {
            Ok(l) => l,
            Err(e) => return Ok(serde_json::json!({ "error": e.to_string(), "kind": e.kind() })),
        };
    let raw: Vec<Option<[f64; 2]>> = input.ideal_px.iter().map(|&p| lens.distort_px(p)).collect();
    let ideal: Vec<Option<[f64; 2]>> = input.raw_px.iter().map(|&p| lens.undistort_px(p)).collect();
    Ok(serde_json::json!({ "raw_of_ideal": raw, "ideal_of_raw": ideal }))
}

fn main() {
    match run() {
        Ok(v) => println!("{v}"),
        Err(e) => {
            eprintln!("oracle_lens: {e}");
            std::process::exit(1);
        }
    }
}

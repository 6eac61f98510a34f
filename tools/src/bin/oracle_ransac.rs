//! Oracle bridge for tests/oracle/test_ransac.py: reads one JSON object on
//! stdin, runs skyloc's 2-D estimation on it and prints one JSON object.
//!
//! Input: `{"op": "fit" | "ransac" | "nn", ...}`
//! * `fit`: `model`, `src`, `dst` (lists of `[x, y]`) → `{"matrix": [9 row-major]}`
//! * `ransac`: as `fit` plus optional `threshold_px`, `max_trials`,
//!   `confidence`, `seed` → `{"found": bool, "matrix", "inliers", "trials"}`
//! * `nn`: `query`, `reference` (lists of rows) → `{"matches": [NnMatch, ...]}`
//!
//! Errors are reported as `{"error": "...", "kind": "..."}` with exit status 0
//! so the test can assert on them.

use serde::Deserialize;
use serde_json::{json, Value};
use skyloc::features::matching::{nearest_neighbours, DescriptorSet};
use skyloc::geometry::ransac::{ransac, RansacParams};
use skyloc::geometry::transform2d::{fit, TransformModel};

#[derive(Deserialize)]
struct Request {
    op: String,
    #[serde(default)]
    model: TransformModel,
    #[serde(default)]
    src: Vec<[f64; 2]>,
    #[serde(default)]
    dst: Vec<[f64; 2]>,
    threshold_px: Option<f64>,
    max_trials: Option<u32>,
    confidence: Option<f64>,
    seed: Option<u64>,
    #[serde(default)]
    query: Vec<Vec<f32>>,
    #[serde(default)]
    reference: Vec<Vec<f32>>,
}

fn flatten(rows: &[Vec<f32>]) -> (Vec<f32>, usize) {
    let dim = rows.first().map_or(1, |r| r.len().max(1));
    (rows.iter().flatten().copied().collect(), dim)
}

fn run(req: &Request) -> skyloc::Result<Value> {
    match req.op.as_str() {
        "fit" => {
            let t = fit(req.model, &req.src, &req.dst)?;
            Ok(json!({ "matrix": t.to_row_major() }))
        }
        "ransac" => {
            let d = RansacParams::default();
            let params = RansacParams {
                model: req.model,
                threshold_px: req.threshold_px.unwrap_or(d.threshold_px),
                max_trials: req.max_trials.unwrap_or(d.max_trials),
                confidence: req.confidence.unwrap_or(d.confidence),
                seed: req.seed.unwrap_or(d.seed),
            };
            Ok(match ransac(&req.src, &req.dst, &params)? {
                Some(f) => json!({
                    "found": true,
                    "matrix": f.transform.to_row_major(),
                    "inliers": f.inliers,
                    "trials": f.trials,
                }),
                None => json!({ "found": false }),
            })
        }
        "nn" => {
            let (q, qd) = flatten(&req.query);
            let (r, rd) = flatten(&req.reference);
            let q = DescriptorSet::new(&q, qd)?;
            let r = DescriptorSet::new(&r, rd)?;
            Ok(json!({ "matches": nearest_neighbours(&q, &r)? }))
        }
        other => Err(skyloc::Error::bad_input("op", format!("unknown op {other:?}"))),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    skyloc_tools::oracle_io::serve::<Request>(run)
}

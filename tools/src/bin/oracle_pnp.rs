//! Oracle driver for `tests/oracle/test_pnp.py`: reads one JSON object on
//! stdin, runs skyloc's planar PnP, prints one JSON object on stdout.
//!
//! Input: `{"mode": "pnp" | "ippe", "camera": {width, height, fx, fy, cx, cy},
//! "image_px": [[x, y], ...], "world_m": [[e, n, u], ...], "params": {...}}`
//! (`params`: any subset of `PnpParams`, default values otherwise).
//!
//! Output for `pnp`: `{"outcome": PnpOutcome}`; for `ippe`:
//! `{"poses": [{"rotation", "translation", "centre_m"}, ...]}`.

use std::io::Read;

use skyloc::geometry::pnp::{solve_planar_ippe, solve_planar_pnp, Correspondence, PnpParams};
use skyloc::imagery::camera::Camera;

#[derive(serde::Deserialize)]
struct Input {
    mode: String,
    camera: Camera,
    image_px: Vec<[f64; 2]>,
    world_m: Vec<[f64; 3]>,
    #[serde(default)]
    params: PnpParams,
}

fn run() -> Result<serde_json::Value, String> {
    let mut text = String::new();
    std::io::stdin().read_to_string(&mut text).map_err(|e| e.to_string())?;
    let input: Input = serde_json::from_str(&text).map_err(|e| format!("bad input JSON: {e}"))?;
    if input.image_px.len() != input.world_m.len() {
        return Err("image_px and world_m differ in length".into());
    }
    let corr: Vec<Correspondence> = input
        .image_px
        .iter()
        .zip(&input.world_m)
        .map(|(&image_px, &world_m)| Correspondence { image_px, world_m })
        .collect();
    match input.mode.as_str() {
        "pnp" => {
            let out =
                solve_planar_pnp(&corr, &input.camera, &input.params).map_err(|e| e.to_string())?;
            Ok(serde_json::json!({ "outcome": out }))
        }
        "ippe" => {
            let poses = solve_planar_ippe(&corr, &input.camera).map_err(|e| e.to_string())?;
            let poses: Vec<serde_json::Value> = poses
                .iter()
                .map(|p| {
                    let mut v = serde_json::to_value(p).unwrap_or_default();
                    v["centre_m"] = serde_json::json!(p.centre());
                    v
                })
                .collect();
            Ok(serde_json::json!({ "poses": poses }))
        }
        other => Err(format!("unknown mode {other:?}")),
    }
}

fn main() {
    match run() {
        Ok(v) => println!("{v}"),
        Err(e) => {
            eprintln!("oracle_pnp: {e}");
            std::process::exit(1);
        }
    }
}

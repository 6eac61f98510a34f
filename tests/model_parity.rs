//! The committed ONNX models run by tract give the outputs PyTorch gave
//! (`models/golden/*.json`, written by `training/export_onnx.py`): the dense
//! map's stored channels element by element, the whole map's statistics and
//! the global descriptor, within the tolerance the golden file states.
//!
//! The golden input is regenerated from the real data by path (a crop of a
//! reference tile, never committed); a missing data folder fails the test.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;

use std::path::{Path, PathBuf};

use serde_json::Value;
use skyloc::features::inference::{find_output, preprocess, Network, Normalization};

fn f32s(path: &Path) -> Vec<f32> {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

/// A JSON array of non-negative integers.
fn uints(v: &Value) -> Vec<usize> {
    v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as usize).collect()
}

fn goldens() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/golden");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_committed_model_matches_its_pytorch_golden_outputs() {
    let golden = goldens();
    assert!(!golden.is_empty(), "no golden files in models/golden");
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    for g in golden {
        let h: Value = serde_json::from_slice(&std::fs::read(&g).unwrap()).unwrap();
        let model_path = models.join(h["model"].as_str().unwrap());
        if !model_path.is_file() {
            panic!("{}: model {} is missing", g.display(), model_path.display());
        }
        let tol = h["tolerance_max_abs"].as_f64().unwrap() as f32;
        let src = &h["source_image"];
        let crop: Vec<u32> = uints(&src["crop_xywh"]).iter().map(|&v| v as u32).collect();
        let img =
            image::load_from_memory(&data::read(src["file"].as_str().unwrap())).unwrap().to_rgb8();
        let input_img =
            image::imageops::crop_imm(&img, crop[0], crop[1], crop[2], crop[3]).to_image();
        let n = &h["normalization"];
        let arr = |v: &Value| -> [f32; 3] {
            let a = v.as_array().unwrap();
            [
                a[0].as_f64().unwrap() as f32,
                a[1].as_f64().unwrap() as f32,
                a[2].as_f64().unwrap() as f32,
            ]
        };
        let norm = Normalization { mean: arr(&n["mean"]), std: arr(&n["std"]) };
        assert_eq!(
            norm,
            Normalization::default(),
            "the runtime's normalization must be the training's"
        );
        let net =
            Network::from_onnx_bytes(&std::fs::read(&model_path).unwrap(), (crop[2], crop[3]))
                .unwrap();
        let input = preprocess(&input_img, (crop[2], crop[3]), &norm).unwrap();
        let out = net.run(&input).unwrap();

        let dense = find_output(&out, "dense").unwrap();
        let full = uints(&h["dense"]["full_shape"]);
        assert_eq!(dense.shape, full);
        let ch = uints(&h["dense"]["channels"]);
        let cells = full[2] * full[3];
        let want = f32s(&g.with_file_name(h["dense"]["file"].as_str().unwrap()));
        let got = &dense.data[ch[0] * cells..ch[1] * cells];
        assert_eq!(want.len(), got.len());
        let max_dense = want.iter().zip(got).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);

        let st = &h["full_stats"];
        let sum: f64 = dense.data.iter().map(|&v| f64::from(v)).sum();
        let sumsq: f64 = dense.data.iter().map(|&v| f64::from(v) * f64::from(v)).sum();
        let (mx, mn) =
            dense.data.iter().fold((f32::MIN, f32::MAX), |(a, b), &v| (a.max(v), b.min(v)));
        let cells_total = dense.data.len() as f64;
        assert!(
            (sum - st["sum"].as_f64().unwrap()).abs() <= f64::from(tol) * cells_total,
            "sum {sum}"
        );
        assert!(
            (sumsq - st["sumsq"].as_f64().unwrap()).abs() / st["sumsq"].as_f64().unwrap() < 1e-4,
            "sumsq {sumsq}"
        );
        assert!((f64::from(mx) - st["max"].as_f64().unwrap()).abs() <= f64::from(tol));
        assert!((f64::from(mn) - st["min"].as_f64().unwrap()).abs() <= f64::from(tol));

        let global = find_output(&out, "global").unwrap();
        let want_g = f32s(&g.with_file_name(h["global"]["file"].as_str().unwrap()));
        let max_global =
            want_g.iter().zip(&global.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        println!("{}: tract vs PyTorch max |Δ| dense {max_dense:.2e}, global {max_global:.2e} (tolerance {tol:.0e})", model_path.display());
        assert!(max_dense <= tol, "dense differs by {max_dense}");
        assert!(max_global <= tol, "global differs by {max_global}");
    }
}

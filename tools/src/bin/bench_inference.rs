//! Native load and run timings of an ONNX model with tract, and of the same
//! model stored as NNEF (a tar of tract's typed graph), for deciding which
//! format the region bundle and the browser should ship.
//!
//! `cargo run -p skyloc-tools --bin bench_inference -- MODEL.onnx [--size S] [--runs N] [--nnef OUT.nnef.tar] [--profile]`
//!
//! Prints one JSON object: per-stage load times in seconds (ONNX decode,
//! translation, typing + decluttering, optimization, planning), the
//! end-to-end `Network::from_onnx_bytes` time, the median run time over
//! `N` runs, and with `--nnef` the NNEF write size and its load +
//! optimize time; with `--profile`, the time per kind of operator over `N`
//! more passes (`Network::profile`). Times are wall clock on this machine;
//! stages run once.

use std::time::Instant;

use serde_json::json;
use skyloc::features::inference::Network;
use tract_onnx::prelude::*;
use tract_onnx::WithOnnx;

fn secs(t: Instant) -> f64 {
    (t.elapsed().as_secs_f64() * 1e4).round() / 1e4
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().ok_or(
        "usage: bench_inference MODEL.onnx [--size S] [--runs N] [--nnef OUT] [--profile]",
    )?;
    let opt =
        |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let size: usize = opt("--size").map_or(Ok(224), |s| s.parse())?;
    let runs: usize = opt("--runs").map_or(Ok(5), |s| s.parse())?;
    let bytes = std::fs::read(path)?;
    let shape = [1, 3, size, size];

    let onnx = tract_onnx::onnx();
    let t = Instant::now();
    let proto = onnx.proto_model_for_read(&mut &bytes[..])?;
    let t_decode = secs(t);
    let t = Instant::now();
    let model = onnx.model_for_proto_model(&proto)?.with_input_fact(0, f32::fact(shape).into())?;
    let t_translate = secs(t);
    let t = Instant::now();
    let typed = model.into_typed()?.into_decluttered()?;
    let t_typed = secs(t);
    let t = Instant::now();
    let optimized = typed.clone().into_optimized()?;
    let t_optimize = secs(t);
    let t = Instant::now();
    let _plan = optimized.into_runnable()?;
    let t_plan = secs(t);

    let t = Instant::now();
    let net = Network::from_onnx_bytes(&bytes, (size as u32, size as u32))?;
    let t_network = secs(t);
    let input = vec![0.1f32; 3 * size * size];
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let out = net.run(&input)?;
        times.push(t.elapsed().as_secs_f64());
        std::hint::black_box(out);
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];

    let mut report = json!({
        "model": path, "bytes": bytes.len(), "input": shape,
        "outputs": net.info().outputs,
        "onnx_load_s": {"decode": t_decode, "translate": t_translate, "type_declutter": t_typed,
                        "optimize": t_optimize, "plan": t_plan},
        "network_from_onnx_bytes_s": t_network,
        "run_median_s": (median * 1e4).round() / 1e4, "runs": times.len(),
    });
    if let Some(out) = opt("--nnef") {
        let nnef = tract_nnef::nnef().with_onnx();
        let file = nnef.write_to_tar(&typed, Vec::new())?;
        std::fs::write(&out, &file)?;
        let t = Instant::now();
        let loaded = nnef.model_for_read(&mut &file[..])?;
        let t_read = secs(t);
        let t = Instant::now();
        let plan = loaded.into_optimized()?.into_runnable()?;
        let t_opt = secs(t);
        let res = plan.run(tvec!(Tensor::from_shape(&shape, &input)?.into_tvalue()))?;
        let first = net.run(&input)?;
        let max_diff = res
            .iter()
            .zip(&first)
            .map(|(a, b)| {
                let a = a.cast_to::<f32>().map(|t| {
                    t.to_plain_array_view::<f32>().map(|v| v.iter().copied().collect::<Vec<_>>())
                });
                match a {
                    Ok(Ok(a)) => {
                        a.iter().zip(&b.data).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
                    }
                    _ => f32::NAN,
                }
            })
            .fold(0.0f32, f32::max);
        report["nnef"] = json!({"path": out, "bytes": file.len(), "read_s": t_read,
                                "optimize_and_plan_s": t_opt, "max_abs_diff_vs_onnx": max_diff});
    }
    if args.iter().any(|a| a == "--profile") {
        let start = Instant::now();
        let clock = || start.elapsed().as_secs_f64() * 1e3;
        report["profile_ms_per_pass"] = json!(net.profile(&input, runs, &clock)?);
    }
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}

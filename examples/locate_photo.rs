//! Localizes one UAV photo with the library: open a region bundle, load the
//! model it was made with, run the pipeline, print where the camera was.
//!
//! `cargo run --example locate_photo -- MODEL.onnx BUNDLE.skyb PHOTO.jpg`
//!
//! Prints the camera centre (WGS84 latitude and longitude, degrees) and the
//! one-sigma east and north uncertainty in metres, or why the photo could
//! not be placed.

use std::path::Path;

use skyloc::features::extractor::Extractor;
use skyloc::features::inference::MAX_MODEL_BYTES;
use skyloc::imagery::photo::Limits;
use skyloc::pipeline::localize::{Localizer, LocateOptions, LocateStatus, Silent};
use skyloc::region::bundle::{Bundle, BundleLimits};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, bundle, photo] = args.as_slice() else {
        return Err("usage: locate_photo MODEL.onnx BUNDLE.skyb PHOTO.jpg".into());
    };

    let model_bytes = std::fs::read(model)?;
    if model_bytes.len() as u64 > MAX_MODEL_BYTES {
        return Err(format!("{model}: larger than {MAX_MODEL_BYTES} bytes").into());
    }
    let extractor = Extractor::from_onnx_bytes(&model_bytes, "model")?;
    // Opened, not read whole: a tile's features are read when it becomes a candidate.
    let bundle = Bundle::open_path(Path::new(bundle), &BundleLimits::default())?;
    let localizer = Localizer::new(extractor, bundle)?;

    let photo_bytes = std::fs::read(photo)?;
    let report = localizer.locate(
        &photo_bytes,
        &Limits::default(),
        &LocateOptions::default(),
        &mut Silent,
    )?;

    if report.status != LocateStatus::Localized {
        let reason = report.reason.as_deref().unwrap_or("no reason given");
        println!("not localized: {reason}");
        return Ok(());
    }
    match (report.lat, report.lon) {
        (Some(lat), Some(lon)) => println!("latitude {lat:.7}°, longitude {lon:.7}°"),
        // A bundle in a local metric frame has no latitude/longitude.
        _ => println!("position in the tiles' frame: {:?}", report.position_crs),
    }
    if let Some(cov) = report.covariance_m2 {
        let (sigma_e, sigma_n) = (cov[0][0].sqrt(), cov[1][1].sqrt());
        println!("sigma {sigma_e:.2} m east, {sigma_n:.2} m north (one standard deviation)");
    }
    Ok(())
}

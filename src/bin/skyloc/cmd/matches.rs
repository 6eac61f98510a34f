//! `skyloc match`: keypoints, matches, RANSAC inliers and the transform
//! between two images.

use std::path::Path;

use serde::Serialize;
use skyloc::imagery::photo::{decode_photo, Limits};
use skyloc::pipeline::rerank::{score_candidate, LocalFeatures, RerankParams};
use skyloc::{Error, Result, ResultExt};

use crate::io::{load_extractor, read_photo, refuse_output_onto_inputs, write_atomically, Input};

/// The output of `skyloc match` (`--json`).
#[derive(Serialize)]
struct MatchOut {
    a: String,
    b: String,
    keypoints: [usize; 2],
    matches: usize,
    inlier_count: usize,
    transform: Option<[f64; 9]>,
    model: String,
    inliers: Vec<[[f64; 2]; 2]>,
}

/// Matches image `a` against `b` with the ONNX `model` and the RANSAC
/// model `ransac_model`, printing the result; with `png`, draws the inliers.
///
/// # Errors
/// Unreadable images or model, an unknown RANSAC model, an output onto an
/// input.
pub fn run(
    a: &Path,
    b: &Path,
    model: &Path,
    ransac_model: &str,
    png: Option<&Path>,
    json: bool,
) -> Result<()> {
    if let Some(png) = png {
        refuse_output_onto_inputs(
            "--png",
            png,
            &[Input::File(a), Input::File(b), Input::File(model)],
        )?;
    }
    let ex = load_extractor(model)?;
    let load = |p: &Path| -> Result<image::RgbImage> {
        Ok(decode_photo(&read_photo(p)?, &Limits::default()).with_context(|| p.display())?.image)
    };
    let (ia, ib) = (load(a)?, load(b)?);
    let (fa, fb) = (ex.describe_tile(&ia, 0)?, ex.describe_tile(&ib, 0)?);
    let params = RerankParams {
        ransac: skyloc::geometry::ransac::RansacParams {
            model: ransac_model.parse()?,
            ..Default::default()
        },
        ..Default::default()
    };
    let qa = LocalFeatures::of_image(&fa, ia.dimensions())?;
    let qb = LocalFeatures::of_image(&fb, ib.dimensions())?;
    let c = score_candidate(&qa, &qb, 0, 0, &params)?;
    let out = MatchOut {
        a: a.display().to_string(),
        b: b.display().to_string(),
        keypoints: [fa.keypoints.len(), fb.keypoints.len()],
        matches: c.matches,
        inlier_count: c.inliers.len(),
        transform: c.transform.as_ref().map(|t| t.to_row_major()),
        model: params.ransac.model.name().into(),
        inliers: c.inliers.iter().map(|p| [p.query_px, p.tile_px]).collect(),
    };
    if let Some(png) = png {
        draw_matches(&ia, &ib, &out.inliers, png)?;
    }
    if json {
        println!(
            "{}",
            serde_json::to_string(&out).map_err(|e| Error::internal("match", e.to_string()))?
        );
    } else {
        println!(
            "{} keypoints / {} keypoints, {} matches, {} inliers ({})",
            out.keypoints[0], out.keypoints[1], out.matches, out.inlier_count, out.model
        );
        if let Some(t) = out.transform {
            println!(
                "transform A→B [{:.4} {:.4} {:.2}; {:.4} {:.4} {:.2}; {:.6} {:.6} {:.4}]",
                t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8]
            );
        }
    }
    Ok(())
}

/// Both images side by side at a common height of at most 800 px, inlier pairs joined by lines.
fn draw_matches(
    a: &image::RgbImage,
    b: &image::RgbImage,
    pairs: &[[[f64; 2]; 2]],
    out: &Path,
) -> Result<()> {
    let h = 800u32.min(a.height().max(b.height()));
    let sa = f64::from(h) / f64::from(a.height());
    let sb = f64::from(h) / f64::from(b.height());
    let ra = image::imageops::resize(
        a,
        ((f64::from(a.width()) * sa).round() as u32).max(1),
        h,
        image::imageops::FilterType::Triangle,
    );
    let rb = image::imageops::resize(
        b,
        ((f64::from(b.width()) * sb).round() as u32).max(1),
        h,
        image::imageops::FilterType::Triangle,
    );
    let mut canvas = image::RgbImage::new(ra.width() + rb.width(), h);
    image::imageops::replace(&mut canvas, &ra, 0, 0);
    image::imageops::replace(&mut canvas, &rb, i64::from(ra.width()), 0);
    for (k, [pa, pb]) in pairs.iter().enumerate() {
        let colour = image::Rgb([
            (50 + k * 67 % 200) as u8,
            (255 - k * 31 % 200) as u8,
            (k * 97 % 255) as u8,
        ]);
        let (x0, y0) = (pa[0] * sa, pa[1] * sa);
        let (x1, y1) = (pb[0] * sb + f64::from(ra.width()), pb[1] * sb);
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            if x >= 0.0 && y >= 0.0 && (x as u32) < canvas.width() && (y as u32) < canvas.height() {
                canvas.put_pixel(x as u32, y as u32, colour);
            }
        }
    }
    let shown = out.display().to_string();
    let format = image::ImageFormat::from_path(out).map_err(|e| {
        Error::bad_input(shown.clone(), format!("no image format for its extension: {e}"))
    })?;
    let mut bytes = Vec::new();
    canvas
        .write_to(&mut std::io::Cursor::new(&mut bytes), format)
        .map_err(|e| Error::bad_input(shown.clone(), e.to_string()))?;
    write_atomically(out, &bytes)
}

//! `skyloc locate`: photos localized against a region bundle.

use std::path::{Path, PathBuf};

use serde_json::json;
use skyloc::error::json_reason;
use skyloc::imagery::photo::{read_metadata, Limits};
use skyloc::pipeline::localize::{LocateReport, LocateStatus};
use skyloc::pipeline::metrics::{camera_centre, pose_error, PoseError};
use skyloc::{Error, ErrorKind, Result, ResultExt};

use crate::args::PipelineArgs;
use crate::csv::{sort_by_capture_time, to_csv, PhotoRow};
use crate::io::{
    expand_photo_folders, read_photo, read_text, refuse_output_onto_inputs, write_atomically,
    Input, WallClock,
};

/// A world → camera pose `{"pose_w2c": [[R | t] rows]}` (OrthoLoC's
/// extrinsics file), metres in the bundle tiles' CRS, z up.
fn read_pose_w2c(path: &Path) -> Result<([[f64; 3]; 3], [f64; 3])> {
    let shown = path.display().to_string();
    let text = read_text(path, "pose JSON")?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::bad_input(shown.clone(), json_reason(&e)))?;
    let m: Option<Vec<Vec<f64>>> = v["pose_w2c"].as_array().and_then(|rows| {
        rows.iter()
            .map(|r| r.as_array().and_then(|r| r.iter().map(|x| x.as_f64()).collect()))
            .collect()
    });
    match m {
        Some(m) if m.len() >= 3 && m.iter().take(3).all(|r| r.len() == 4) => Ok((
            std::array::from_fn(|i| std::array::from_fn(|j| m[i][j])),
            std::array::from_fn(|i| m[i][3]),
        )),
        _ => Err(Error::bad_input(shown, "need \"pose_w2c\": a 3×4 [R | t] of numbers")),
    }
}

/// What `skyloc locate` was asked: the photos (folders among them expanded
/// to their photos), the pipeline, a true pose, the outputs.
pub struct LocateRequest<'a> {
    /// Photos, and folders of photos ([`expand_photo_folders`]).
    pub photos: &'a [PathBuf],
    /// The pipeline switches, model and bundle.
    pub args: &'a PipelineArgs,
    /// `--pose-gt`: the true pose of the single photo.
    pub pose_gt: Option<&'a Path>,
    /// `--csv`: where to write one row per photo ([`crate::csv`]).
    pub csv: Option<&'a Path>,
    /// `--json`: one JSON object per photo on stdout.
    pub json: bool,
}

/// Localizes each photo of `req`, printing its report or its error; a photo
/// that cannot be read or located does not stop the others; with `--csv`,
/// writes every photo's row, errors included, in order of capture time.
/// `Ok(None)` when every photo was located (localized or not), else the
/// worst kind of the photos' errors (internal over any other); `Err` for
/// what fails them all (options, a folder without photos, the bundle, the
/// model, the pose file, a CSV onto an input or that cannot be written).
///
/// # Errors
/// What fails every photo.
pub fn run(req: &LocateRequest) -> Result<Option<ErrorKind>> {
    let LocateRequest { args, json, .. } = *req;
    let opts = args.options()?;
    let photos = expand_photo_folders(req.photos)?;
    let truth = match req.pose_gt {
        Some(_) if photos.len() != 1 => {
            return Err(Error::bad_input("--pose-gt", "give exactly one photo with a pose"))
        }
        Some(p) => Some(read_pose_w2c(p)?),
        None => None,
    };
    if let Some(out) = req.csv {
        refuse_csv_onto_inputs(out, &photos, req)?;
    }
    let loc = args.localizer()?;
    let mut worst: Option<ErrorKind> = None;
    let mut rows = Vec::new();
    for p in &photos {
        let (located, captured) = match read_photo(p) {
            Ok(bytes) => {
                let located = loc
                    .locate(&bytes, &Limits::default(), &opts, &mut WallClock::new())
                    .with_context(|| p.display());
                // A photo that fails may still say when it was taken.
                let captured = located
                    .is_err()
                    .then(|| read_metadata(&bytes, &Limits::default()).ok()?.captured())
                    .flatten();
                (located, captured)
            }
            Err(e) => (Err(e), None),
        };
        let report = match located {
            Ok(r) => r,
            Err(e) => {
                if json {
                    println!(
                        "{}",
                        json!({"photo": p.display().to_string(), "status": "error", "kind": e.kind(), "error": e.to_string()})
                    );
                } else {
                    eprintln!("skyloc: {e}");
                }
                if worst != Some(ErrorKind::Internal) {
                    worst = Some(e.kind());
                }
                rows.push(PhotoRow::failed(p, captured, &e));
                continue;
            }
        };
        rows.push(PhotoRow::located(p, &report));
        let pose_error = truth.as_ref().and_then(|(r, t)| pose_error_of(&report, r, t));
        if json {
            let mut v = serde_json::to_value(&report)
                .map_err(|e| Error::internal("report", e.to_string()))?;
            v["photo"] = json!(p.display().to_string());
            v["top5_names"] = json!(report.top5.iter().map(|c| c.name.clone()).collect::<Vec<_>>());
            if let Some((r, t)) = &truth {
                v["true_centre"] = json!(camera_centre(r, t));
                v["pose_error"] = json!(pose_error);
            }
            println!("{v}");
        } else {
            print_report(p, &report);
            if let Some((r, t)) = &truth {
                let c = camera_centre(r, t);
                match pose_error {
                    Some(e) => println!(
                        "  vs true pose: centre {:.2} m (horizontal {:.2} m, height {:+.2} m), rotation {:.2}°",
                        e.centre_m, e.horizontal_m, e.height_m, e.rotation_deg
                    ),
                    None => println!(
                        "  vs true pose: no pose to compare (true centre {:.2}, {:.2}, {:.2})",
                        c[0], c[1], c[2]
                    ),
                }
            }
        }
    }
    if let Some(out) = req.csv {
        sort_by_capture_time(&mut rows);
        write_atomically(out, to_csv(&rows).as_bytes())?;
    }
    Ok(worst)
}

/// `BadInput` when the CSV `out` would replace a file `locate` reads: a
/// photo, the model, the bundle, the intrinsics or the pose file.
fn refuse_csv_onto_inputs(out: &Path, photos: &[PathBuf], req: &LocateRequest) -> Result<()> {
    let (bundle, model) = (req.args.bundle_path().ok(), req.args.model_path());
    let mut inputs = vec![Input::File(&model)];
    inputs.extend(bundle.as_deref().map(Input::File));
    inputs.extend(req.args.intrinsics.as_deref().map(|i| Input::File(Path::new(i))));
    inputs.extend(req.pose_gt.map(Input::File));
    inputs.extend(photos.iter().map(|p| Input::File(p)));
    refuse_output_onto_inputs("--csv", out, &inputs)
}

/// The error of a localized report's pose against a true world → camera pose
/// in the top tile's CRS metres (`None` when not localized).
fn pose_error_of(r: &LocateReport, rot: &[[f64; 3]; 3], t: &[f64; 3]) -> Option<PoseError> {
    let (p, h, est) = (r.position_crs?, r.height_m?, r.rotation_w2c?);
    Some(pose_error([p.x, p.y, h], &est, camera_centre(rot, t), rot))
}

/// Prints the text report of photo `p`.
fn print_report(p: &Path, r: &LocateReport) {
    match &r.captured {
        Some(t) => println!("{}  (taken {t})", p.display()),
        None => println!("{}", p.display()),
    }
    match (r.lat, r.lon, r.position_crs) {
        (Some(a), Some(b), _) => println!(
            "  localized   {a:.7}, {b:.7}  height {:.1} m  heading {:.1}°",
            r.height_m.unwrap_or(f64::NAN),
            r.heading_deg.unwrap_or(f64::NAN)
        ),
        (_, _, Some(p)) if r.status == LocateStatus::Localized => {
            println!(
                "  localized   x {:.2}, y {:.2} ({})  height {:.1} m  heading {:.1}°",
                p.x,
                p.y,
                p.crs,
                r.height_m.unwrap_or(f64::NAN),
                r.heading_deg.unwrap_or(f64::NAN)
            )
        }
        _ => println!("  not localized: {}", r.reason.as_deref().unwrap_or("")),
    }
    if let Some(e) = r.gps_error_m {
        println!("  error vs photo GNSS {e:.2} m");
    }
    println!(
        "  inliers {} of {}; top-5 {:?}",
        r.inliers,
        r.correspondences,
        r.top5.iter().map(|c| (c.name.as_str(), c.inliers)).collect::<Vec<_>>()
    );
    let t = &r.timings_ms;
    println!(
        "  ms: decode {:.0} features {:.0} global {:.1} rerank {:.0} pnp {:.1} total {:.0}",
        t.decode, t.features, t.global, t.rerank, t.pnp, t.total
    );
}

//! `skyloc photo`: what skyloc reads from photos.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::json;
use skyloc::imagery::camera::Camera;
use skyloc::imagery::photo::{read_metadata, Limits, PhotoMetadata};
use skyloc::{Result, ResultExt};

use crate::io::read_photo;

/// What skyloc reads from one photo.
#[derive(Serialize)]
pub struct PhotoReport {
    /// The photo's path as given.
    pub path: String,
    /// Its metadata.
    pub metadata: PhotoMetadata,
    /// The camera `locate` would assume from the EXIF.
    pub camera: Camera,
    /// Where that camera's focal length came from.
    pub intrinsics_source: skyloc::imagery::camera::IntrinsicsSource,
    /// The DJI `DewarpData` lens `locate` would dewarp by, if any.
    pub lens: Option<skyloc::imagery::lens::Lens>,
    /// Why a `DewarpData` calibration would be ignored.
    pub lens_note: Option<String>,
}

/// What skyloc reads from the photo `path`.
pub fn photo_report(path: &Path) -> Result<PhotoReport> {
    let bytes = read_photo(path)?;
    let metadata = read_metadata(&bytes, &Limits::default()).with_context(|| path.display())?;
    let (camera, intrinsics_source) = Camera::from_exif(
        metadata.width,
        metadata.height,
        metadata.focal_length_mm,
        metadata.focal_35mm_mm,
        metadata.model.as_deref(),
    )
    .with_context(|| path.display())?;
    let (lens, lens_note) =
        match skyloc::pipeline::localize::dji_lens(&metadata, &camera, intrinsics_source) {
            Ok(l) => (l, None),
            Err(why) => (None, Some(why)),
        };
    Ok(PhotoReport {
        path: path.display().to_string(),
        metadata,
        camera,
        intrinsics_source,
        lens,
        lens_note,
    })
}

/// Prints what skyloc reads from each of `photos`.
///
/// # Errors
/// The first photo that cannot be read.
pub fn run(photos: &[PathBuf], json: bool) -> Result<()> {
    let reports = photos.iter().map(|p| photo_report(p)).collect::<Result<Vec<_>>>()?;
    if json {
        println!("{}", json!({ "photos": reports }));
        return Ok(());
    }
    for r in &reports {
        let m = &r.metadata;
        println!("{}: {}×{} {:?}", r.path, m.width, m.height, m.format);
        match &m.gps {
            Some(g) => println!(
                "  GNSS       {:.7}, {:.7}  altitude {}",
                g.lat_deg,
                g.lon_deg,
                g.altitude_m.map_or("-".into(), |a| format!("{a:.1} m"))
            ),
            None => println!("  GNSS       none"),
        }
        if let Some(d) = &m.dji {
            println!(
                "  DJI XMP    relative altitude {}  gimbal yaw {} pitch {}",
                fmt_opt(d.relative_altitude_m, "m"),
                fmt_opt(d.gimbal_yaw_deg, "°"),
                fmt_opt(d.gimbal_pitch_deg, "°")
            );
        }
        let c = &r.camera;
        println!(
            "  camera     fx {:.1} fy {:.1} cx {:.1} cy {:.1} px ({:?})",
            c.fx, c.fy, c.cx, c.cy, r.intrinsics_source
        );
        if let Some(l) = &r.lens {
            let (c, d) = (&l.camera, &l.distortion);
            println!(
                "  lens       DewarpData fx {:.1} fy {:.1} cx {:.1} cy {:.1} px, k1 {} k2 {} p1 {} p2 {} k3 {} (locate dewarps by it)",
                c.fx, c.fy, c.cx, c.cy, d.k1, d.k2, d.p1, d.p2, d.k3
            );
        }
        for n in m.notes.iter().chain(&r.lens_note) {
            println!("  note       {n}");
        }
    }
    Ok(())
}

/// `v` with one decimal and `unit`, or `-`.
fn fmt_opt(v: Option<f64>, unit: &str) -> String {
    v.map_or("-".into(), |v| format!("{v:.1} {unit}"))
}

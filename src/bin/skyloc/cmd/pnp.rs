//! `skyloc pnp`: a planar PnP from pixel ↔ latitude/longitude
//! correspondences.

use std::path::Path;

use serde::Deserialize;
use skyloc::geo::projection::LatLon;
use skyloc::imagery::camera::Camera;
use skyloc::pipeline::position::{
    position_from_correspondences, GroundCorrespondence, PositionParams,
};
use skyloc::{Error, Result};

use crate::io::read_text;

/// Input of `skyloc pnp`: a camera and pixel ↔ ground correspondences.
#[derive(Deserialize)]
struct PnpRequest {
    /// Explicit intrinsics, or `image_size` + `hfov_deg`.
    camera: Option<Camera>,
    image_size: Option<(u32, u32)>,
    hfov_deg: Option<f64>,
    /// Pixel (crate convention) and the ground point it sees.
    points: Vec<PnpPoint>,
    #[serde(default)]
    params: PositionParams,
}

/// One correspondence of a [`PnpRequest`].
#[derive(Deserialize)]
struct PnpPoint {
    px: [f64; 2],
    lat: f64,
    lon: f64,
}

/// Solves the PnP request in `file` (`-`: standard input) and prints the
/// position estimate.
///
/// # Errors
/// An unreadable or malformed request.
pub fn run(file: &Path, json: bool) -> Result<()> {
    let text = read_text(file, "pnp request")?;
    let req: PnpRequest = serde_json::from_str(&text).map_err(|e| {
        Error::bad_input(file.display().to_string(), skyloc::error::json_reason(&e))
    })?;
    let camera = match (req.camera, req.image_size, req.hfov_deg) {
        (Some(c), _, _) => c,
        (None, Some((w, h)), Some(fov)) => Camera::from_hfov(w, h, fov)?,
        _ => {
            return Err(Error::bad_input(
                "pnp request",
                "give `camera` or both `image_size` and `hfov_deg`",
            ))
        }
    };
    let points: Vec<GroundCorrespondence> = req
        .points
        .iter()
        .map(|p| GroundCorrespondence {
            image_px: p.px,
            ground: LatLon { lat_deg: p.lat, lon_deg: p.lon },
        })
        .collect();
    let estimate = position_from_correspondences(&points, &camera, &req.params)?;
    if json {
        println!(
            "{}",
            serde_json::to_string(&estimate).map_err(|e| Error::internal("json", e.to_string()))?
        );
    } else {
        println!("{estimate}");
    }
    Ok(())
}

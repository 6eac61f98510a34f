//! `skyloc region`: the georeferenced tiles of a folder, and where photos'
//! own GNSS positions fall on them.

use std::path::{Path, PathBuf};

use serde_json::json;
use skyloc::geo::georef::{load_region_folder_with, Crs, RegionOptions, TileGeoref};
use skyloc::geo::projection::LatLon;
use skyloc::{Result, ResultExt};

use super::photo::photo_report;

/// Prints the georeferenced tiles of `dir` (CRS override `crs`) and the
/// tiles each of `photos`' GNSS position falls on.
///
/// # Errors
/// An unreadable folder or photo, a bad `--crs`.
pub fn run(dir: &Path, photos: &[PathBuf], crs: Option<&str>, json: bool) -> Result<()> {
    let crs_override = crs.map(Crs::parse).transpose().context("--crs")?;
    let region = load_region_folder_with(dir, &RegionOptions { crs_override })?;
    let mut tiles = Vec::new();
    for (path, tile) in &region.tiles {
        // A local metric frame has no latitude/longitude: report its own coordinates.
        let centre = match tile.transform.crs {
            Crs::LocalMetric => {
                let [x, y] = tile.transform.pixel_to_crs(tile.centre_pixel());
                json!({"x": x, "y": y})
            }
            _ => centre_json(tile.centre_latlon().with_context(|| path.display())?),
        };
        let footprint = tile.footprint_m().with_context(|| path.display())?;
        let gsd = tile.ground_sample_distance_m().with_context(|| path.display())?;
        tiles.push(json!({
            "path": path.display().to_string(), "name": tile.name, "width": tile.width, "height": tile.height,
            "crs": format!("{:?}", tile.transform.crs), "centre": centre, "footprint_m": footprint, "gsd_m": gsd,
        }));
    }
    let mut placed = Vec::new();
    for p in photos {
        let r = photo_report(p)?;
        let gps =
            r.metadata.gps.as_ref().map(|g| LatLon { lat_deg: g.lat_deg, lon_deg: g.lon_deg });
        let on: Vec<_> = match gps {
            Some(ll) => region
                .tiles
                .iter()
                .filter(|(_, t)| t.contains_latlon(ll))
                .map(|(_, t)| tile_pixel_json(t, ll))
                .collect::<Result<_>>()?,
            None => Vec::new(),
        };
        placed.push(json!({"photo": r.path, "gnss": gps.map(centre_json), "on_tiles": on}));
    }
    if json {
        let skipped: Vec<_> = region
            .skipped
            .iter()
            .map(|(p, why)| json!({"path": p.display().to_string(), "reason": why}))
            .collect();
        println!("{}", json!({"tiles": tiles, "skipped": skipped, "photos": placed}));
        return Ok(());
    }
    println!("{}: {} georeferenced tile(s)", dir.display(), region.tiles.len());
    for t in &tiles {
        let c = &t["centre"];
        let (a, b) =
            if c.get("lat").is_some() { (&c["lat"], &c["lon"]) } else { (&c["x"], &c["y"]) };
        println!(
            "  {:<24} {}×{} px  centre {:.6}, {:.6}  {:.0} m × {:.0} m  {:.3} m/px",
            t["name"].as_str().unwrap_or(""),
            t["width"],
            t["height"],
            a.as_f64().unwrap_or(f64::NAN),
            b.as_f64().unwrap_or(f64::NAN),
            t["footprint_m"][0].as_f64().unwrap_or(f64::NAN),
            t["footprint_m"][1].as_f64().unwrap_or(f64::NAN),
            t["gsd_m"].as_f64().unwrap_or(f64::NAN)
        );
    }
    for (p, why) in &region.skipped {
        println!("  skipped {}: {why}", p.display());
    }
    for p in &placed {
        let on = p["on_tiles"].as_array().map_or(0, Vec::len);
        println!(
            "  photo {}: GNSS on {on} tile(s) {}",
            p["photo"].as_str().unwrap_or(""),
            p["on_tiles"]
        );
    }
    Ok(())
}

/// `{"lat", "lon"}` of `ll`.
fn centre_json(ll: LatLon) -> serde_json::Value {
    json!({"lat": ll.lat_deg, "lon": ll.lon_deg})
}

/// `{"tile", "pixel"}`: where `ll` lies in tile `t`.
fn tile_pixel_json(t: &TileGeoref, ll: LatLon) -> Result<serde_json::Value> {
    let px = t.transform.latlon_to_pixel(ll)?;
    Ok(json!({"tile": t.name, "pixel": px}))
}

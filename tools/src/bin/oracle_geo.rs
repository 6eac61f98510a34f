//! Oracle driver for `skyloc::geo::projection` (compared against pyproj by
//! `tests/oracle/test_geo.py`).
//!
//! Reads one JSON object on stdin:
//! `{"forward": [[lat, lon, epsg|null], ...], "inverse": [[epsg, easting, northing], ...],
//!   "mercator": [[lat, lon], ...], "mercator_inverse": [[x, y], ...]}`
//! and prints `{"forward": [[epsg, e, n] | null], "forward_utm_crate": [[e, n] | null],
//! "inverse": [[lat, lon] | null], "mercator": [[x, y] | null], "mercator_inverse": [[lat, lon] | null]}`.
//! `null` marks a point skyloc refused (an error), so the test can check refusals too.
//! `forward_utm_crate` is the `utm` crate's answer (same zone, hemisphere by latitude sign),
//! kept only to document why skyloc does not use it.

use serde_json::{json, Value};
use skyloc::geo::projection::{self, LatLon, Utm, UtmZone};
use std::io::Read;

fn nums(v: &Value) -> Vec<Vec<Option<f64>>> {
    v.as_array()
        .map(|rows| {
            rows.iter()
                .map(|r| {
                    r.as_array().map(|c| c.iter().map(Value::as_f64).collect()).unwrap_or_default()
                })
                .collect()
        })
        .unwrap_or_default()
}

fn main() {
    let mut input = String::new();
    if let Err(e) = std::io::stdin().read_to_string(&mut input) {
        eprintln!("cannot read stdin: {e}");
        std::process::exit(2);
    }
    let req: Value = match serde_json::from_str(&input) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("bad JSON: {e}");
            std::process::exit(2);
        }
    };
    let mut forward = Vec::new();
    let mut forward_crate = Vec::new();
    for r in nums(&req["forward"]) {
        let (lat, lon) = (
            r.first().copied().flatten().unwrap_or(f64::NAN),
            r.get(1).copied().flatten().unwrap_or(f64::NAN),
        );
        let zone = r.get(2).copied().flatten().map(|c| UtmZone::from_epsg(c as u32));
        let out = LatLon::new(lat, lon).and_then(|p| match zone {
            Some(z) => projection::to_utm_in(p, z?),
            None => projection::to_utm(p),
        });
        match out {
            Ok(u) => {
                forward.push(json!([u.zone.epsg(), u.easting_m, u.northing_m]));
                let same_hemisphere = u.zone.north == (lat > 0.0);
                if same_hemisphere {
                    let (n, e, _) = utm::to_utm_wgs84(lat, lon, u.zone.number);
                    forward_crate.push(json!([e, n]));
                } else {
                    forward_crate.push(Value::Null);
                }
            }
            Err(_) => {
                forward.push(Value::Null);
                forward_crate.push(Value::Null);
            }
        }
    }
    let mut inverse = Vec::new();
    for r in nums(&req["inverse"]) {
        let code = r.first().copied().flatten().unwrap_or(0.0) as u32;
        let out = UtmZone::from_epsg(code).and_then(|zone| {
            projection::from_utm(&Utm {
                zone,
                easting_m: r.get(1).copied().flatten().unwrap_or(f64::NAN),
                northing_m: r.get(2).copied().flatten().unwrap_or(f64::NAN),
            })
        });
        inverse.push(out.map_or(Value::Null, |p| json!([p.lat_deg, p.lon_deg])));
    }
    let mut merc = Vec::new();
    for r in nums(&req["mercator"]) {
        let p = LatLon::new(
            r.first().copied().flatten().unwrap_or(f64::NAN),
            r.get(1).copied().flatten().unwrap_or(f64::NAN),
        );
        merc.push(p.and_then(projection::to_web_mercator).map_or(Value::Null, |xy| json!(xy)));
    }
    let mut merc_inv = Vec::new();
    for r in nums(&req["mercator_inverse"]) {
        let xy = [
            r.first().copied().flatten().unwrap_or(f64::NAN),
            r.get(1).copied().flatten().unwrap_or(f64::NAN),
        ];
        merc_inv.push(
            projection::from_web_mercator(xy)
                .map_or(Value::Null, |p| json!([p.lat_deg, p.lon_deg])),
        );
    }
    println!(
        "{}",
        json!({"forward": forward, "forward_utm_crate": forward_crate, "inverse": inverse,
               "mercator": merc, "mercator_inverse": merc_inv})
    );
}

//! The `skyloc` binary as a user runs it: real photos, real reference
//! folders, bad input, and the `pnp` tool on a known camera.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;
use data::data_dir;

use std::process::{Command, Output};

use skyloc::camera::Camera;
use skyloc::geo::{LatLon, LocalFrame};
use skyloc::pnp::Pose;


fn skyloc(args: &[&str], stdin: Option<&str>) -> Output {
    use std::io::Write;
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_skyloc"));
    cmd.args(args).stdin(std::process::Stdio::piped()).stdout(std::process::Stdio::piped());
    let mut child = cmd.spawn().expect("run skyloc");
    if let Some(text) = stdin {
        child.stdin.take().expect("stdin").write_all(text.as_bytes()).expect("write stdin");
    }
    drop(child.stdin.take());
    child.wait_with_output().expect("skyloc output")
}

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn photo_reports_brighton_gnss_and_camera() {
    let p = data_dir().join("brighton-beach/images/DJI_0021.JPG");
    let out = skyloc(&["photo", p.to_str().unwrap(), "--json"], None);
    assert!(out.status.success());
    let v = json(&out);
    let m = &v["photos"][0];
    // ground_truth.csv: 46.84286514, -91.99417664, rel. altitude 40.1 m.
    assert!((m["metadata"]["gps"]["lat_deg"].as_f64().unwrap() - 46.84286514).abs() < 1e-7);
    assert!((m["metadata"]["gps"]["lon_deg"].as_f64().unwrap() + 91.99417664).abs() < 1e-7);
    assert_eq!(m["metadata"]["dji"]["relative_altitude_m"].as_f64(), Some(40.1));
    assert_eq!(m["intrinsics_source"], "sensor_width");
    assert!((m["camera"]["fx"].as_f64().unwrap() - 2340.0).abs() < 5.0);
}

#[test]
fn region_places_photo_gnss_on_the_orthophoto() {
    let d = data_dir().join("brighton-beach");
    let ref_dir = d.join("reference");
    let photo = d.join("images/DJI_0019.JPG");
    let out = skyloc(&["region", ref_dir.to_str().unwrap(), "--photos", photo.to_str().unwrap(), "--json"], None);
    assert!(out.status.success());
    let v = json(&out);
    assert_eq!(v["tiles"].as_array().unwrap().len(), 1);
    // ground_truth.csv gives ortho_px 11.65, 98.32 (corner-based): ours is 0.5 less.
    let px = &v["photos"][0]["on_tiles"][0]["pixel"];
    assert!((px[0].as_f64().unwrap() - 11.15).abs() < 0.02, "{px}");
    assert!((px[1].as_f64().unwrap() - 97.82).abs() < 0.02, "{px}");
}

#[test]
fn bad_input_is_a_clear_error_with_exit_status_1() {
    let out = skyloc(&["photo", "-", "--json"], Some("this is not a photo\n"));
    assert_eq!(out.status.code(), Some(1));
    let v = json(&out);
    assert_eq!(v["status"], "error");
    assert_eq!(v["kind"], "bad_input");
    assert!(v["error"].as_str().unwrap().contains("not a JPEG or PNG"), "{v}");

    let out = skyloc(&["region", "/nonexistent-skyloc-folder", "--json"], None);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(json(&out)["status"], "error");
}

#[test]
fn pnp_tool_recovers_a_known_camera() {
    let origin = LatLon { lat_deg: 55.5423, lon_deg: 38.2462 };
    let frame = LocalFrame::from_latlon(origin).unwrap();
    let camera = Camera::from_hfov(1200, 900, 70.0).unwrap();
    // Nadir, 80 m up, image top facing east (heading 90°).
    let r = nalgebra::Matrix3::new(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let pose = Pose::from_centre(r, [12.0, -7.0, 80.0]);
    let mut points = Vec::new();
    for i in 0..80 {
        let (e, n) = (-40.0 + (i % 10) as f64 * 9.0 + 12.0, -30.0 + (i / 10) as f64 * 8.0 - 7.0);
        let px = pose.project(&camera, [e, n, 0.0]).unwrap();
        let ll = frame.local_to_latlon([e, n]).unwrap();
        points.push(serde_json::json!({"px": px, "lat": ll.lat_deg, "lon": ll.lon_deg}));
    }
    let req = serde_json::json!({"image_size": [1200, 900], "hfov_deg": 70.0, "points": points}).to_string();
    let out = skyloc(&["pnp", "-", "--json"], Some(&req));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let v = json(&out);
    assert_eq!(v["status"], "localized", "{v}");
    let got = LatLon { lat_deg: v["lat_deg"].as_f64().unwrap(), lon_deg: v["lon_deg"].as_f64().unwrap() };
    let en = frame.latlon_to_local(got).unwrap();
    assert!((en[0] - 12.0).abs() < 1e-3 && (en[1] + 7.0).abs() < 1e-3, "{en:?}");
    assert!((v["height_m"].as_f64().unwrap() - 80.0).abs() < 1e-3);
    assert!((v["heading_deg"].as_f64().unwrap() - 90.0).abs() < 1e-3, "{v}");
}

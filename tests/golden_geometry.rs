//! The golden geometry problem natively: its answer is the recorded one
//! (`tests/golden/geometry_fix.json`, bit for bit), and it is a correct one
//! (the camera the problem was generated from).
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/golden_problem.rs"]
mod golden_problem;

use golden_problem::{compare, solve, GoldenAnswer};

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/geometry_fix.json");

#[test]
fn golden_problem_is_solved_correctly() {
    let a = solve();
    assert_eq!(a.status, "Localized", "{a:?}");
    // The camera was 120 m above local (290, -110) of 46.8426, -91.9940, heading 30°.
    let frame = skyloc::geo::projection::LocalFrame::from_latlon(skyloc::geo::projection::LatLon {
        lat_deg: 46.8426,
        lon_deg: -91.9940,
    })
    .unwrap();
    let en = frame
        .latlon_to_local(skyloc::geo::projection::LatLon { lat_deg: a.lat_deg, lon_deg: a.lon_deg })
        .unwrap();
    let err = ((en[0] - 290.0).powi(2) + (en[1] + 110.0).powi(2)).sqrt();
    assert!(err < 0.5, "position error {err} m");
    assert!((a.height_m - 120.0).abs() < 0.5, "height {}", a.height_m);
    assert!((a.heading_deg - 30.0).abs() < 0.5, "heading {}", a.heading_deg);
    assert!(a.pnp_inliers >= 100, "{} inliers", a.pnp_inliers);
}

#[test]
fn golden_problem_matches_the_recorded_answer() {
    let a = solve();
    if std::env::var_os("SKYLOC_BLESS").is_some() {
        std::fs::write(GOLDEN, serde_json::to_string_pretty(&a).unwrap()).unwrap();
    }
    let text = std::fs::read_to_string(GOLDEN).expect("golden file (run once with SKYLOC_BLESS=1)");
    let want: GoldenAnswer = serde_json::from_str(&text).unwrap();
    let worst = compare(&a, &want).unwrap();
    assert_eq!(worst, 0.0, "native answer drifted from the recording by {worst:e} (relative)");
}

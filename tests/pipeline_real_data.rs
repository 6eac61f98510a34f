//! The whole pipeline on real data: bundles built from the shared reference
//! imagery with the committed model, real photos localized against them.
//!
//! What is asserted is what must hold for any model: every photo runs end to
//! end; a photo of another region is **not localized**; whatever is reported
//! as localized is within [`MAX_TRUSTED_ERROR_M`] of the photo's own EXIF
//! GNSS (a confident wrong fix is the failure that matters); runs are
//! deterministic; bundles round-trip and reject corruption. On top of that, a
//! floor under what the shipped model reaches on Brighton
//! ([`MIN_BRIGHTON_LOCALIZED`], [`MAX_BRIGHTON_MEDIAN_ERROR_M`]; full figures
//! from `skyloc eval` in docs/results.md): raise it when a model improves.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;

use std::sync::OnceLock;

use skyloc::bundle::{write_bundle, Bundle, BundleLimits, TilingInfo};
use skyloc::features::Extractor;
use skyloc::georef::{load_region_folder_with, RegionOptions};
use skyloc::localize::{Localizer, LocateOptions, LocateStatus, Silent};
use skyloc::photo::Limits;
use skyloc::reference::describe_reference_image;
use skyloc::tiling::{DEFAULT_TILE_OVERLAP, DEFAULT_TILE_SIDE_M};

/// A fix reported as localized must be at least this close to the photo's
/// GNSS (metres): beyond it the trust checks have let a wrong pose through.
const MAX_TRUSTED_ERROR_M: f64 = 25.0;

/// Brighton photos (of 12) the shipped model must localize against the
/// Brighton-only bundle (measured: 8, errors 1.0–8.7 m, with the pooled
/// pairs merged and the recorded height/yaw restricting the pose search; 6
/// before).
const MIN_BRIGHTON_LOCALIZED: usize = 7;

/// Largest median error (metres) of the localized Brighton photos (measured 1.6 m;
/// the goal is ≤ 5 m).
const MAX_BRIGHTON_MEDIAN_ERROR_M: f64 = 5.0;

fn model_bytes() -> &'static [u8] {
    static M: OnceLock<Vec<u8>> = OnceLock::new();
    M.get_or_init(|| {
        std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/models/skyloc.onnx"))
            .expect("models/skyloc.onnx")
    })
}

fn extractor() -> Extractor {
    Extractor::from_onnx_bytes(model_bytes(), "skyloc").expect("model loads")
}

fn bundle_bytes(rel_dir: &str, region: &str) -> Vec<u8> {
    let ex = extractor();
    let dir = data::data_dir().join(rel_dir);
    let folder = load_region_folder_with(&dir, &RegionOptions::default()).unwrap();
    let tiling = TilingInfo {
        tile_side_m: DEFAULT_TILE_SIDE_M,
        overlap: DEFAULT_TILE_OVERLAP,
        max_keypoints: 512,
    };
    let mut records = Vec::new();
    for (path, georef) in &folder.tiles {
        let img = image::open(path).unwrap().to_rgb8();
        records.extend(describe_reference_image(&ex, &img, georef, region, "t", &tiling).unwrap());
    }
    write_bundle(ex.model(), &tiling, &records).unwrap()
}

fn brighton() -> &'static Localizer {
    static L: OnceLock<Localizer> = OnceLock::new();
    L.get_or_init(|| {
        let b = Bundle::from_bytes(
            &bundle_bytes("brighton-beach/reference", "brighton-beach"),
            &BundleLimits::default(),
        )
        .unwrap();
        Localizer::new(extractor(), b).unwrap()
    })
}

fn photos() -> Vec<String> {
    let csv = String::from_utf8(data::read("brighton-beach/ground_truth.csv")).unwrap();
    csv.lines().skip(1).filter_map(|l| l.split(',').next().map(str::to_owned)).collect()
}

#[test]
fn every_brighton_photo_runs_and_no_fix_is_confidently_wrong() {
    let loc = brighton();
    let names = photos();
    assert_eq!(names.len(), 12);
    let mut errors = Vec::new();
    for name in &names {
        let bytes = data::read(&format!("brighton-beach/images/{name}"));
        let r =
            loc.locate(&bytes, &Limits::default(), &LocateOptions::default(), &mut Silent).unwrap();
        assert!(r.photo_gps.is_some(), "{name}: EXIF GNSS is read");
        // The DJI yaw prior: the recorded yaw alone, and yaw + 180° only when that fails.
        let views = r.views.len();
        assert!(
            views == 2 || (views == 1 && r.status == LocateStatus::Localized),
            "{name}: {views} views"
        );
        assert!(
            r.photo_gsd_m.is_some_and(|g| (0.012..0.025).contains(&g)),
            "{name}: scale prior {:?}",
            r.photo_gsd_m
        );
        assert_eq!(r.pose_model, "nadir", "{name}: a gimbal-nadir photo uses the nadir solver");
        match r.status {
            LocateStatus::Localized => {
                let e = r.gps_error_m.unwrap();
                errors.push(e);
                println!("{name}: localized, {e:.2} m from its GNSS, {} inliers", r.inliers);
                assert!(e <= MAX_TRUSTED_ERROR_M, "{name}: localized {e:.1} m from its GNSS");
                assert!(r.lat.is_some() && r.covariance_m2.is_some() && r.footprint.is_some());
            }
            LocateStatus::NotLocalized => {
                println!("{name}: not localized: {}", r.reason.clone().unwrap_or_default());
                assert!(r.lat.is_none() && r.reason.is_some());
            }
        }
    }
    println!("localized {} of {}", errors.len(), names.len());
    assert!(errors.len() >= MIN_BRIGHTON_LOCALIZED, "localized {} of 12: {errors:?}", errors.len());
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    assert!(median <= MAX_BRIGHTON_MEDIAN_ERROR_M, "median error {median:.2} m: {errors:?}");
}

#[test]
fn a_photo_of_another_region_is_not_localized() {
    let bytes = data::read("aero-vloc-sample/queries/0.jpg");
    let r = brighton()
        .locate(&bytes, &Limits::default(), &LocateOptions::default(), &mut Silent)
        .unwrap();
    assert_eq!(r.status, LocateStatus::NotLocalized, "{r:?}");
    assert!(r.lat.is_none() && r.reason.is_some());
    assert_eq!(r.views.len(), 4, "no yaw prior: four rotations");
}

#[test]
fn the_same_photo_gives_the_same_report() {
    let bytes = data::read("brighton-beach/images/DJI_0030.JPG");
    let a = brighton()
        .locate(&bytes, &Limits::default(), &LocateOptions::default(), &mut Silent)
        .unwrap();
    let b = brighton()
        .locate(&bytes, &Limits::default(), &LocateOptions::default(), &mut Silent)
        .unwrap();
    assert_eq!(a, b);
}

#[test]
fn bad_photos_are_errors_and_the_localizer_stays_usable() {
    let loc = brighton();
    let good = data::read("brighton-beach/images/DJI_0033.JPG");
    for bad in [b"not an image at all".to_vec(), good[..good.len() / 3].to_vec(), Vec::new()] {
        let e = loc
            .locate(&bad, &Limits::default(), &LocateOptions::default(), &mut Silent)
            .unwrap_err();
        assert_eq!(e.kind(), skyloc::ErrorKind::BadInput, "{e}");
    }
    let tiny = Limits { max_pixels: 1_000_000, ..Limits::default() };
    assert_eq!(
        loc.locate(&good, &tiny, &LocateOptions::default(), &mut Silent).unwrap_err().kind(),
        skyloc::ErrorKind::Limits
    );
    assert!(loc.locate(&good, &Limits::default(), &LocateOptions::default(), &mut Silent).is_ok());
}

#[test]
fn a_bundle_of_another_model_or_a_damaged_bundle_is_refused() {
    let bytes = bundle_bytes("brighton-beach/reference", "brighton-beach");
    let ok = Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap();
    assert_eq!(ok.tiles().len(), 4);
    assert!(ok.check_model(&skyloc::bundle::sha256_hex(b"another model")).is_err());
    let e = Bundle::from_bytes(&bytes[..bytes.len() - 100], &BundleLimits::default()).unwrap_err();
    assert!(e.to_string().contains("checksum"), "{e}");
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 1;
    assert!(Bundle::from_bytes(&flipped, &BundleLimits::default()).is_err());
}

use super::levels::scale_levels;
use super::photo::{camera_of, wrap};
use super::places::Support;
use super::trust::{check_confirmation, widen_for_competitors};
use super::*;
use crate::geo::projection::LatLon;
use crate::imagery::camera::{Camera, IntrinsicsSource};
use crate::imagery::lens::Distortion;
use crate::imagery::photo::{decode_photo, Limits, Photo};
use crate::pipeline::position::{EstimateStatus, PositionEstimate};

/// A 400 × 225 FC300S photo (EXIF focal length 3.61 mm: fx ≈ 234 px)
/// with the given DJI dewarp tags and EXIF orientation.
fn dji_photo(dewarp: Option<[f64; 9]>, flag: Option<f64>, orientation: u16) -> Photo {
    Photo {
        image: image::RgbImage::new(400, 225),
        metadata: crate::imagery::photo::PhotoMetadata {
            format: crate::imagery::photo::ImageFormat::Jpeg,
            width: 400,
            height: 225,
            orientation,
            gps: None,
            focal_length_mm: Some(3.61),
            focal_35mm_mm: Some(20.0),
            make: Some("DJI".into()),
            model: Some("FC300S".into()),
            datetime_original: None,
            dji: Some(crate::imagery::photo::DjiXmp {
                dewarp_data: dewarp,
                dewarp_flag: flag,
                ..Default::default()
            }),
            notes: Vec::new(),
        },
    }
}

#[test]
fn dji_dewarp_data_is_used_only_where_it_fits_the_image() {
    let cal = [236.0, 235.0, 1.5, -2.0, -0.1, 0.02, 0.001, -0.001, 0.0];
    let photo = dji_photo(Some(cal), Some(0.0), 1);
    let opts = LocateOptions::default();
    let (camera, source, lens, note) = camera_of(&photo, &opts.view).unwrap();
    assert_eq!(source, IntrinsicsSource::DjiDewarpData);
    assert_eq!((camera.fx, camera.fy), (236.0, 235.0));
    // The principal point is given from the photo centre.
    assert_eq!((camera.cx, camera.cy), (199.5 + 1.5, 112.0 - 2.0));
    assert_eq!(lens.unwrap().distortion.k1, -0.1);
    assert!(note.is_empty(), "{note:?}");
    // Switched off, or absent: the EXIF pinhole, no lens.
    let off = ViewOptions { dewarp: false, ..ViewOptions::default() };
    let (c, s, l, n) = camera_of(&photo, &off).unwrap();
    assert_eq!((s, l, n), (IntrinsicsSource::SensorWidth, None, Vec::new()));
    assert!((c.fx - 234.04).abs() < 0.01, "{}", c.fx);
    assert_eq!(camera_of(&dji_photo(None, None, 1), &opts.view).unwrap().2, None);
    // Ignored, with the reason: already dewarped, stored turned, a resized photo,
    // a model that folds within the photo.
    let mut resized = cal;
    resized[0] *= 2.0;
    resized[1] *= 2.0;
    let mut folding = cal;
    folding[4] = -0.9;
    for (photo, why) in [
        (dji_photo(Some(cal), Some(1.0), 1), "already dewarped"),
        (dji_photo(Some(cal), None, 6), "orientation 6"),
        (dji_photo(Some(resized), None, 1), "2.02× the EXIF one"),
        (dji_photo(Some(folding), None, 1), "folds"),
    ] {
        let (c, s, l, n) = camera_of(&photo, &opts.view).unwrap();
        assert_eq!((s, l), (IntrinsicsSource::SensorWidth, None));
        assert!((c.fx - 234.04).abs() < 0.01);
        let [n] = n.as_slice() else { panic!("{n:?}") };
        assert!(n.starts_with("DewarpData ignored") && n.contains(why), "{n}");
    }
}

#[test]
fn given_distortion_needs_given_intrinsics() {
    let photo = dji_photo(None, None, 1);
    let d = Distortion { k1: -0.05, ..Distortion::default() };
    let alone = ViewOptions { distortion: Some(d), ..ViewOptions::default() };
    let e = camera_of(&photo, &alone).unwrap_err();
    assert!(e.to_string().contains("give the intrinsics too"), "{e}");
    let both = ViewOptions {
        intrinsics: Some([240.0, 240.0, 199.5, 112.0]),
        distortion: Some(d),
        ..ViewOptions::default()
    };
    let (c, s, l, _) = camera_of(&photo, &both).unwrap();
    assert_eq!((s, c.fx), (IntrinsicsSource::Given, 240.0));
    assert_eq!(l.unwrap().distortion, d);
}

#[test]
fn tiles_group_into_scale_levels_by_network_gsd() {
    // Two regions at 50 m (0.223 m/px, edge tiles a little off) and one at 100 m.
    let gsd = [0.446, 0.223, 0.229, 0.45, 0.221, 0.446];
    let (levels, of) = scale_levels(&gsd);
    assert_eq!(levels.len(), 2, "{levels:?}");
    assert_eq!(levels[0].1, vec![1, 2, 4]);
    assert_eq!(levels[1].1, vec![0, 3, 5]);
    assert_eq!((levels[0].0, levels[1].0), (0.223, 0.446));
    assert_eq!(of, vec![1, 0, 0, 1, 0, 1]);
    // One side: one level, whatever the rounding of edge tiles.
    let (one, of) = scale_levels(&[0.45, 0.446, 0.47]);
    assert_eq!((one.len(), of), (1, vec![0, 0, 0]));
    // A chain of small steps does not merge levels 2× apart: each level is
    // measured from its own finest tile.
    let chain: Vec<f64> = (0..10).map(|i| 1.0 + 0.09 * f64::from(i)).collect();
    let (levels, _) = scale_levels(&chain);
    assert!(levels.len() >= 5, "{levels:?}");
}

#[test]
fn distances_beyond_a_utm_zone_are_great_circle_metres() {
    let brighton = LatLon { lat_deg: 46.8426, lon_deg: -91.9945 };
    let near = LatLon { lat_deg: 46.8426, lon_deg: -91.9932 };
    let d = horizontal_distance_m(brighton, near).unwrap();
    assert!((d - 99.0).abs() < 1.0, "{d}");
    // A quarter of the equator: π/2 · mean radius.
    let (a, b) = (LatLon { lat_deg: 0.0, lon_deg: 0.0 }, LatLon { lat_deg: 0.0, lon_deg: 90.0 });
    let q = horizontal_distance_m(a, b).unwrap();
    assert!((q - std::f64::consts::FRAC_PI_2 * 6_371_008.8).abs() < 1e-3, "{q}");
    // Brighton Beach (Duluth) to the aero-vloc map (Moscow region): about
    // 8 000 km, whichever end the zone is taken from.
    let moscow = LatLon { lat_deg: 55.5423, lon_deg: 38.2462 };
    let (x, y) = (
        horizontal_distance_m(brighton, moscow).unwrap(),
        horizontal_distance_m(moscow, brighton).unwrap(),
    );
    assert!((7.5e6..8.5e6).contains(&x) && (x - y).abs() < 1e-6, "{x} {y}");
    assert_eq!(horizontal_distance_m(brighton, LatLon { lat_deg: 95.0, lon_deg: 0.0 }), None);
}

/// A localized fix at (46.8, −92.0) with a unit covariance.
fn localized_fix() -> PositionEstimate {
    PositionEstimate {
        status: EstimateStatus::Localized,
        lat_deg: Some(46.8),
        lon_deg: Some(-92.0),
        height_m: Some(40.0),
        heading_deg: Some(45.0),
        tilt_deg: Some(0.0),
        inliers: 30,
        correspondences: 40,
        rmse_px: Some(2.0),
        covariance_en_m2: Some([[1.0, 0.0], [0.0, 1.0]]),
        reason: None,
        footprint_latlon: None,
        position_crs: None,
        rotation_w2c: None,
        top_tiles: vec![0, 1],
        solved: None,
    }
}

#[test]
fn a_fix_needs_the_confirming_tiles() {
    let mut f = localized_fix();
    check_confirmation(&mut f, 2, MIN_CONFIRMING_TILES);
    assert_eq!(f.status, EstimateStatus::Localized);
    check_confirmation(&mut f, 1, MIN_CONFIRMING_TILES);
    assert_eq!((f.status, f.lat_deg, f.solved), (EstimateStatus::Fallback, None, None));
    assert!(f.reason.as_deref().is_some_and(|r| r.contains("needed 2, got 1")), "{f:?}");
}

#[test]
fn a_competing_tile_widens_the_ellipse_to_reach_it() {
    // The agreeing tile has 20 inliers; one contradicting tile with 18 puts
    // the photo 30 m east, one with 9 (under half of 20: chance) 500 m north.
    let support = Support {
        strongest_agreeing: 20,
        competing: vec![(18, [30.0, 0.0]), (9, [0.0, 500.0])],
        ..Support::default()
    };
    let mut f = localized_fix();
    assert_eq!(widen_for_competitors(&mut f, &support), 1);
    let [[ee, en], [ne, nn]] = f.covariance_en_m2.unwrap();
    let w = 18.0 / 38.0;
    assert!((ee - (1.0 + w * 900.0)).abs() < 1e-9 && (nn - 1.0).abs() < 1e-9, "{ee} {nn}");
    assert!(en.abs() < 1e-12 && ne.abs() < 1e-12);
    // The competing place lies inside the 95 % ellipse (2.45 σ) of the fix.
    let m = crate::pipeline::metrics::mahalanobis_2d([30.0, 0.0], f.covariance_en_m2.unwrap());
    assert!(m.is_some_and(|m| m < 2.45), "{m:?}");
}

#[test]
fn without_competing_tiles_the_ellipse_is_unchanged() {
    let weak = Support {
        strongest_agreeing: 60,
        competing: vec![(20, [40.0, 40.0])],
        ..Support::default()
    };
    let mut f = localized_fix();
    assert_eq!(widen_for_competitors(&mut f, &weak), 0);
    assert_eq!(f.covariance_en_m2, Some([[1.0, 0.0], [0.0, 1.0]]));
    let strong = Support { strongest_agreeing: 10, ..weak };
    let mut not_localized = PositionEstimate { status: EstimateStatus::Fallback, ..f };
    assert_eq!(widen_for_competitors(&mut not_localized, &strong), 0);
    assert_eq!(not_localized.covariance_en_m2, Some([[1.0, 0.0], [0.0, 1.0]]));
}

#[test]
fn wrap_and_rotation_steps() {
    assert_eq!(wrap(-45.0), 315.0);
    assert_eq!(wrap(725.0), 5.0);
    let mut png = Vec::new();
    image::DynamicImage::ImageRgb8(image::RgbImage::new(4, 4))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let p = decode_photo(&png, &Limits::default()).unwrap();
    assert_eq!(rotations(&p, RotationSearch::Steps(4)), vec![0.0, 90.0, 180.0, 270.0]);
    assert_eq!(rotations(&p, RotationSearch::Auto).len(), DEFAULT_ROTATION_STEPS as usize);
    let mut q = p.clone();
    q.metadata.dji =
        Some(crate::imagery::photo::DjiXmp { gimbal_yaw_deg: Some(45.0), ..Default::default() });
    assert_eq!(rotations(&q, RotationSearch::Auto), vec![45.0, 225.0]);
}

#[test]
fn scale_prior_needs_altitude_and_a_near_nadir_gimbal() {
    let mut png = Vec::new();
    image::DynamicImage::ImageRgb8(image::RgbImage::new(4, 4))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let mut p = decode_photo(&png, &Limits::default()).unwrap();
    let cam = Camera::new(4000, 2250, 2340.0, 2340.0, 1999.5, 1124.5).unwrap();
    assert_eq!(scale_prior_m(&p, &cam), None, "no XMP, no prior");
    let dji = |alt, pitch| {
        Some(crate::imagery::photo::DjiXmp {
            relative_altitude_m: alt,
            gimbal_pitch_deg: pitch,
            ..Default::default()
        })
    };
    p.metadata.dji = dji(Some(40.0), Some(-89.9));
    assert!((scale_prior_m(&p, &cam).unwrap() - 40.0 / 2340.0).abs() < 1e-15);
    p.metadata.dji = dji(Some(40.0), None);
    assert!(scale_prior_m(&p, &cam).is_some(), "no pitch recorded: assumed nadir");
    p.metadata.dji = dji(Some(40.0), Some(-45.0));
    assert_eq!(scale_prior_m(&p, &cam), None, "oblique gimbal");
    p.metadata.dji = dji(Some(0.5), Some(-90.0));
    assert_eq!(scale_prior_m(&p, &cam), None, "on the ground");
    assert_eq!(relative_altitude_m(&p), Some(0.5));
    p.metadata.dji = dji(Some(MAX_RELATIVE_ALTITUDE_M), Some(-90.0));
    assert!(scale_prior_m(&p, &cam).is_some());
    for absurd in [MAX_RELATIVE_ALTITUDE_M + 1.0, 99_000.0, f64::NAN, -40.0] {
        p.metadata.dji = dji(Some(absurd), Some(-90.0));
        assert_eq!(scale_prior_m(&p, &cam), None, "altitude {absurd}");
        assert_eq!(relative_altitude_m(&p), None, "altitude {absurd}");
    }
}

#[test]
fn horizontal_distance_is_planar_utm_metres() {
    let a = LatLon { lat_deg: 46.8426, lon_deg: -91.9945 };
    let b = LatLon { lat_deg: 46.8426 + 100.0 / 111_180.0, lon_deg: -91.9945 };
    let d = horizontal_distance_m(a, b).unwrap();
    assert!((d - 100.0).abs() < 0.5, "{d}");
    assert_eq!(horizontal_distance_m(a, a), Some(0.0));
}

use super::*;
use crate::geo::georef::TileGeoref;
use crate::geo::georef::{Crs, GeoTransform};
use crate::geo::projection::LatLon;
use crate::geo::projection::{to_utm, UtmZone};
use crate::geometry::pnp::{Correspondence, PnpParams};
use crate::imagery::camera::Camera;
use crate::pipeline::rerank::InlierPair;
use crate::pipeline::rerank::RankedCandidate;
use nalgebra::{Matrix3, Vector3};

#[test]
fn the_reported_covariance_is_the_larger_of_first_order_and_jackknife() {
    let s = |first: [[f64; 2]; 2], jack: Option<[[f64; 2]; 2]>| crate::geometry::pnp::PnpSolution {
        pose: crate::geometry::pnp::Pose::from_centre(Matrix3::identity(), [0.0; 3]),
        centre_m: [0.0; 3],
        heading_deg: 0.0,
        tilt_deg: 0.0,
        inliers: Vec::new(),
        rmse_px: 0.0,
        covariance_en_m2: first,
        jackknife_covariance_en_m2: jack,
        iterations: 0,
    };
    // By the largest eigenvalue, not the trace: a long thin ellipse (4 m² one way)
    // beats a round one (3 m² both ways, trace 6).
    let round = [[3.0, 0.0], [0.0, 3.0]];
    let long = [[2.05, 1.95], [1.95, 2.05]];
    assert_eq!(reported_covariance(&s(round, Some(long))), long);
    assert_eq!(reported_covariance(&s(long, Some(round))), long);
    assert_eq!(reported_covariance(&s(round, None)), round);
}

/// A 0.5 m/px, 400 px north-up UTM tile whose top-left corner is at `(e0, n0)`.
fn tile(name: &str, zone: UtmZone, e0: f64, n0: f64) -> TileGeoref {
    TileGeoref {
        name: name.into(),
        width: 400,
        height: 400,
        transform: GeoTransform {
            crs: Crs::Utm(zone),
            origin_x: e0,
            origin_y: n0,
            pixel_width: 0.5,
            pixel_height: 0.5,
        },
    }
}

/// Tiles `a` and `b` (see [`tile`]) whose top-left corners lie 100 m
/// north of a point near Brighton Beach (returned as UTM), `a`'s 100 m
/// west of it and `b`'s `b_east_m` east of it (−100: the same ground as
/// `a`); a 1000 × 750 px, 70° camera; the frame centred on `a`.
fn two_tiles(b_east_m: f64) -> (crate::geo::projection::Utm, Vec<TileGeoref>, Camera, GroundFrame) {
    let u = to_utm(LatLon { lat_deg: 46.8426, lon_deg: -91.9945 }).unwrap();
    let tiles = vec![
        tile("a", u.zone, u.easting_m - 100.0, u.northing_m + 100.0),
        tile("b", u.zone, u.easting_m + b_east_m, u.northing_m + 100.0),
    ];
    let camera = Camera::from_hfov(1000, 750, 70.0).unwrap();
    let frame = GroundFrame::centred_on(&tiles[0]).unwrap();
    (u, tiles, camera, frame)
}

/// A nadir camera 60 m above `(east, north)` of the frame, image up = north.
fn nadir_pose(centre: [f64; 3]) -> crate::geometry::pnp::Pose {
    // Camera x = east, y = south, z = down.
    let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let t = -(r * Vector3::new(centre[0], centre[1], centre[2]));
    crate::geometry::pnp::Pose { rotation: r, translation: t }
}

/// One candidate per tile whose inliers are the tile pixels `tile_px(k)`,
/// `k < n`, that `pose` sees inside a 1000 × 750 image, exactly projected.
fn seen_by(
    tiles: &[TileGeoref],
    frame: &GroundFrame,
    pose: &crate::geometry::pnp::Pose,
    camera: &Camera,
    n: usize,
    tile_px: impl Fn(usize) -> [f64; 2],
) -> Vec<RankedCandidate> {
    tiles
        .iter()
        .enumerate()
        .map(|(id, t)| {
            let inliers: Vec<InlierPair> = (0..n)
                .filter_map(|k| {
                    let px = tile_px(k);
                    let q = pose.project(camera, lift_to_ground(t, frame, px).unwrap())?;
                    (q[0] >= 0.0 && q[1] >= 0.0 && q[0] < 1000.0 && q[1] < 750.0)
                        .then_some(InlierPair { query_kp: k, tile_kp: k, query_px: q, tile_px: px })
                })
                .collect();
            RankedCandidate {
                tile: id,
                global_rank: id,
                matches: inliers.len(),
                score: id as f64,
                inliers,
                transform: None,
            }
        })
        .collect()
}

#[test]
fn duplicates_of_one_keypoint_merge_within_the_radius_only() {
    let c = |x: f64, e: f64| Correspondence { image_px: [x, 5.0], world_m: [e, 0.0, 0.0] };
    let pts = [c(1.0, 10.0), c(2.0, 50.0), c(1.0, 11.0), c(1.0, 30.0), c(2.0, 50.4), c(3.0, 10.0)];
    let m = merge_duplicates(&pts, 1.5);
    let got: Vec<([f64; 2], f64)> = m.iter().map(|c| (c.image_px, c.world_m[0])).collect();
    assert_eq!(
        got,
        vec![([1.0, 5.0], 10.5), ([2.0, 5.0], 50.2), ([1.0, 5.0], 30.0), ([3.0, 5.0], 10.0)]
    );
    assert_eq!(merge_duplicates(&pts, 0.0).len(), pts.len());
    assert!(merge_duplicates(&[], 1.0).is_empty());
}

#[test]
fn a_keypoint_seen_in_overlapping_tiles_counts_once() {
    // The same ground twice: every photo keypoint is matched in both tiles.
    let (_, tiles, camera, frame) = two_tiles(-100.0);
    let pose = nadir_pose([0.0, 0.0, 60.0]);
    let ranked = seen_by(&tiles, &frame, &pose, &camera, 8, |k| {
        [150.0 + 13.0 * k as f64, 160.0 + (k * 37 % 80) as f64]
    });
    assert_eq!(ranked[0].inliers.len(), 8);
    let plain = PositionParams {
        pose_model: PoseModel::Nadir,
        pnp: PnpParams { min_inliers: 12, ..PnpParams::default() },
        ..PositionParams::default()
    };
    let fix = estimate_position(&ranked, &tiles, &camera, &plain).unwrap();
    assert_eq!((fix.status, fix.correspondences, fix.inliers), (EstimateStatus::Localized, 16, 16));
    let merged = PositionParams { merge_radius_m: Some(0.5), ..plain };
    let fix = estimate_position(&ranked, &tiles, &camera, &merged).unwrap();
    assert_eq!(fix.correspondences, 8);
    assert_eq!(fix.status, EstimateStatus::Fallback, "8 observations are fewer than 12: {fix}");
}

#[test]
fn pooled_pnp_recovers_the_camera_over_two_tiles() {
    let (u, tiles, camera, frame) = two_tiles(100.0);
    let GroundFrame::Geographic(local) = frame else { panic!("UTM tiles: geographic frame") };
    let truth_local = [35.0, -12.0, 60.0];
    let pose = nadir_pose(truth_local);
    let ranked = seen_by(&tiles, &frame, &pose, &camera, 60, |k| {
        [13.0 + 6.5 * k as f64, 17.0 + (k * 37 % 380) as f64]
    });
    let fix = estimate_position(&ranked, &tiles, &camera, &PositionParams::default()).unwrap();
    assert_eq!(fix.status, EstimateStatus::Localized, "{fix}");
    let want = local.local_to_latlon([truth_local[0], truth_local[1]]).unwrap();
    let got = LatLon { lat_deg: fix.lat_deg.unwrap(), lon_deg: fix.lon_deg.unwrap() };
    let err = local.latlon_to_local(got).unwrap();
    let want_local = local.latlon_to_local(want).unwrap();
    let d = ((err[0] - want_local[0]).powi(2) + (err[1] - want_local[1]).powi(2)).sqrt();
    assert!(d < 1e-3, "position error {d} m");
    assert!((fix.height_m.unwrap() - 60.0).abs() < 1e-3);
    // Exact pairs leave no pixel noise: the covariance is the floor of one 0.5 m tile pixel.
    let [[ee, en], [ne, nn]] = fix.covariance_en_m2.unwrap();
    for (got, want) in [(ee, 0.25), (nn, 0.25), (en, 0.0), (ne, 0.0)] {
        assert!((got - want).abs() < 1e-6, "{:?}", fix.covariance_en_m2);
    }
    assert_eq!(fix.top_tiles, vec![0, 1]);
    let p = fix.position_crs.unwrap();
    let c = tiles[0].transform.pixel_to_crs(tiles[0].centre_pixel());
    assert_eq!(p.crs, Crs::Utm(u.zone));
    assert!((p.x - (c[0] + 35.0)).abs() < 1e-3 && (p.y - (c[1] - 12.0)).abs() < 1e-3, "{p:?}");
}

#[test]
fn the_fix_depends_on_the_pooled_candidates_and_not_on_their_order() {
    let u = to_utm(LatLon { lat_deg: 46.8426, lon_deg: -91.9945 }).unwrap();
    let tiles: Vec<TileGeoref> = ["e", "c", "a", "d", "b"]
        .iter()
        .enumerate()
        .map(|(i, n)| tile(n, u.zone, u.easting_m - 120.0 + 40.0 * i as f64, u.northing_m + 90.0))
        .collect();
    let camera = Camera::from_hfov(1000, 750, 70.0).unwrap();
    let frame = GroundFrame::centred_on(&tiles[0]).unwrap();
    let pose = nadir_pose([30.0, -20.0, 60.0]);
    let mut ranked = seen_by(&tiles, &frame, &pose, &camera, 40, |k| {
        [20.0 + 9.0 * k as f64, 30.0 + (k * 53 % 340) as f64]
    });
    // A third of each tile's pairs are wrong, so RANSAC's samples matter.
    for (t, c) in ranked.iter_mut().enumerate() {
        for (k, p) in c.inliers.iter_mut().enumerate().filter(|(k, _)| k % 3 == t % 3) {
            p.tile_px = [(k * 71 % 400) as f64, (k * 29 % 400) as f64];
        }
    }
    let params = PositionParams::default();
    let fix = estimate_position(&ranked, &tiles, &camera, &params).unwrap();
    assert_eq!(fix.status, EstimateStatus::Localized, "{fix}");
    for order in [[4, 3, 2, 1, 0], [2, 0, 4, 1, 3]] {
        let permuted: Vec<RankedCandidate> = order.iter().map(|&i| ranked[i].clone()).collect();
        let other = estimate_position(&permuted, &tiles, &camera, &params).unwrap();
        assert_eq!(
            (other.lat_deg, other.lon_deg, other.height_m, other.inliers, other.rmse_px),
            (fix.lat_deg, fix.lon_deg, fix.height_m, fix.inliers, fix.rmse_px),
            "order {order:?}"
        );
    }
}

#[test]
fn tiles_agree_with_the_pose_they_were_seen_by_and_not_with_another() {
    let (_, mut tiles, camera, frame) = two_tiles(100.0);
    tiles.push(local_tile("l", 0.0, 0.0));
    let px = |k: usize| [13.0 + 6.5 * k as f64, 17.0 + (k * 37 % 380) as f64];
    let geo = &tiles[..2];
    let ranked = seen_by(geo, &frame, &nadir_pose([35.0, -12.0, 60.0]), &camera, 60, px);
    let fix = estimate_position(&ranked, geo, &camera, &PositionParams::default()).unwrap();
    assert_eq!(fix.status, EstimateStatus::Localized, "{fix}");
    for c in &ranked {
        assert_eq!(fix.agreeing_inliers(c, &tiles, &camera).unwrap(), Some(c.inliers.len()));
    }
    // Tile a seen from 40 m further east: the same pixels, other ground.
    let elsewhere = seen_by(geo, &frame, &nadir_pose([75.0, -12.0, 60.0]), &camera, 60, px);
    assert!(!elsewhere[0].inliers.is_empty());
    assert_eq!(fix.agreeing_inliers(&elsewhere[0], &tiles, &camera).unwrap(), Some(0));
    // A tile that cannot be expressed in the fix's frame cannot agree.
    let mut local = elsewhere[0].clone();
    local.tile = 2;
    assert_eq!(fix.agreeing_inliers(&local, &tiles, &camera).unwrap(), None);
    // No pose, no agreement; an unknown tile id is the caller's error.
    let none = PositionEstimate::not_localized("test");
    assert_eq!(none.agreeing_inliers(&ranked[0], &tiles, &camera).unwrap(), Some(0));
    local.tile = 9;
    let e = fix.agreeing_inliers(&local, &tiles, &camera).unwrap_err();
    assert_eq!(e.kind(), crate::ErrorKind::BadInput, "{e}");
}

/// A 0.2 m/px, 500 px tile of a local metric CRS whose top-left corner is at `(x0, y0)`.
fn local_tile(name: &str, x0: f64, y0: f64) -> TileGeoref {
    TileGeoref {
        name: name.into(),
        width: 500,
        height: 500,
        transform: GeoTransform {
            crs: Crs::LocalMetric,
            origin_x: x0,
            origin_y: y0,
            pixel_width: 0.2,
            pixel_height: 0.2,
        },
    }
}

#[test]
fn local_metric_tiles_give_crs_metres_and_rotation_but_no_latlon() {
    let tiles = vec![local_tile("a", -90.0, 90.0), local_tile("b", 10.0, 90.0)];
    let frame = GroundFrame::centred_on(&tiles[0]).unwrap();
    assert_eq!(frame, GroundFrame::Unanchored { origin: [-40.0, 40.0] });
    assert_eq!(frame.local_to_latlon([1.0, 2.0]).unwrap(), None);
    let camera = Camera::from_hfov(1000, 750, 70.0).unwrap();
    // Camera 45 m above local (-30, 25): frame coordinates (10, -15).
    let pose = nadir_pose([10.0, -15.0, 45.0]);
    let ranked = seen_by(&tiles, &frame, &pose, &camera, 80, |k| {
        [6.0 * k as f64 + 3.0, (k * 53 % 490) as f64]
    });
    let fix = estimate_position(&ranked, &tiles, &camera, &PositionParams::default()).unwrap();
    assert_eq!(fix.status, EstimateStatus::Localized, "{fix}");
    assert_eq!((fix.lat_deg, fix.lon_deg, &fix.footprint_latlon), (None, None, &None));
    let p = fix.position_crs.unwrap();
    assert_eq!(p.crs, Crs::LocalMetric);
    assert!((p.x + 30.0).abs() < 1e-3 && (p.y - 25.0).abs() < 1e-3, "{p:?}");
    assert!((fix.height_m.unwrap() - 45.0).abs() < 1e-3);
    let r = fix.rotation_w2c.unwrap();
    for (i, row) in r.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            assert!((v - pose.rotation[(i, j)]).abs() < 1e-6, "R[{i}][{j}] = {v}");
        }
    }
}

#[test]
fn local_and_geographic_tiles_do_not_mix_in_one_frame() {
    let u = to_utm(LatLon { lat_deg: 46.8426, lon_deg: -91.9945 }).unwrap();
    let utm = tile("u", u.zone, u.easting_m, u.northing_m);
    let local = local_tile("l", 0.0, 0.0);
    let geo = GroundFrame::centred_on(&utm).unwrap();
    let unanchored = GroundFrame::centred_on(&local).unwrap();
    for (f, t) in [(geo, &local), (unanchored, &utm)] {
        let e = f.pixel_to_local(t, [0.0, 0.0]).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Unsupported, "{e}");
    }
}

#[test]
fn no_support_is_not_localized_and_weak_support_falls_back() {
    let ll = LatLon { lat_deg: 60.4, lon_deg: 22.46 };
    let u = to_utm(ll).unwrap();
    let tiles = vec![tile("a", u.zone, u.easting_m, u.northing_m)];
    let camera = Camera::from_hfov(800, 600, 70.0).unwrap();
    let empty = RankedCandidate {
        tile: 0,
        global_rank: 0,
        matches: 0,
        score: f64::INFINITY,
        inliers: vec![],
        transform: None,
    };
    let fix = estimate_position(
        std::slice::from_ref(&empty),
        &tiles,
        &camera,
        &PositionParams::default(),
    )
    .unwrap();
    assert_eq!(fix.status, EstimateStatus::NotLocalized);
    assert!(fix.lat_deg.is_none());

    let few = RankedCandidate {
        inliers: (0..3)
            .map(|k| InlierPair {
                query_kp: k,
                tile_kp: k,
                query_px: [100.0 * k as f64, 50.0],
                tile_px: [10.0 * k as f64, 40.0],
            })
            .collect(),
        ..empty
    };
    let fix = estimate_position(&[few], &tiles, &camera, &PositionParams::default()).unwrap();
    assert_eq!(fix.status, EstimateStatus::Fallback);
    let c = tiles[0].centre_latlon().unwrap();
    assert_eq!((fix.lat_deg, fix.lon_deg), (Some(c.lat_deg), Some(c.lon_deg)));
    assert!(fix.reason.unwrap().contains("too few"));
}

#[test]
fn unknown_tile_id_is_bad_input() {
    let camera = Camera::from_hfov(800, 600, 70.0).unwrap();
    let c = RankedCandidate {
        tile: 7,
        global_rank: 0,
        matches: 1,
        score: 1.0,
        inliers: vec![InlierPair {
            query_kp: 0,
            tile_kp: 0,
            query_px: [1.0, 1.0],
            tile_px: [1.0, 1.0],
        }],
        transform: None,
    };
    let e = estimate_position(&[c], &[], &camera, &PositionParams::default()).unwrap_err();
    assert_eq!(e.kind(), crate::ErrorKind::BadInput);
}

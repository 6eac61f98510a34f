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

use skyloc::features::extractor::Extractor;
use skyloc::features::views::{ShrunkPhoto, View};
use skyloc::geo::georef::Crs;
use skyloc::geo::georef::{load_region_folder_with, RegionOptions};
use skyloc::geo::projection::LatLon;
use skyloc::imagery::photo::Limits;
use skyloc::parallel::block_on;
use skyloc::pipeline::localize::{
    horizontal_distance_m, Localizer, LocateOptions, LocateStatus, LoopbackOffload, RerankPrior,
    Silent, DEFAULT_ROTATION_STEPS, MIN_CONFIRMING_TILES,
};
use skyloc::pipeline::metrics::{camera_centre, pose_error};
use skyloc::pipeline::position::PoseModel;
use skyloc::region::bundle::{write_bundle, Bundle, BundleLimits, TileInput, TilingInfo};
use skyloc::region::reference::{
    decode_reference_image, describe_reference_image, NODATA_MARGIN_NET_PX,
};
use skyloc::region::tiling::{DEFAULT_TILE_OVERLAP, DEFAULT_TILE_SIDE_M};

/// A fix reported as localized must be at least this close to the photo's
/// GNSS (metres): beyond it the trust checks have let a wrong pose through.
const MAX_TRUSTED_ERROR_M: f64 = 25.0;

/// Ground side of the Brighton tiles, metres, as `scripts/build-bundle.sh`
/// cuts Brighton in the default bundle (its photos see 68 × 38 m from 40 m
/// up, and are described whole in overlapping crops at the tiles' scale).
const BRIGHTON_TILE_SIDE_M: f64 = 40.0;

/// Brighton photos (of 12) the shipped model must localize against the
/// Brighton-only bundle (measured: 11, errors 0.1–2.5 m, with 40 m tiles and
/// the confirmation under the priors; 9 without that, 8 with the 100 m tiles
/// of earlier sessions). The floor is the measured
/// figure: it guards against a regression, not against noise (every run is
/// seeded and gives the same fixes).
const MIN_BRIGHTON_LOCALIZED: usize = 11;

/// Largest median error (metres) of the localized Brighton photos (measured 1.4 m;
/// the goal is ≤ 5 m).
const MAX_BRIGHTON_MEDIAN_ERROR_M: f64 = 5.0;

/// Largest horizontal distance (metres) between the OrthoLoC frame's fix and
/// its true camera centre (measured 1.9 m; the camera is 100 m up and tilted
/// 25°, and its height is the poorly constrained coordinate, ~14 m off).
const MAX_ORTHOLOC_HORIZONTAL_ERROR_M: f64 = 10.0;

/// Largest rotation error (degrees) of the OrthoLoC frame's pose (measured 2.2°).
const MAX_ORTHOLOC_ROTATION_ERROR_DEG: f64 = 5.0;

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

/// A bundle of the region in `rel_dir`, cut into tiles of `side_m` metres.
fn bundle_bytes(rel_dir: &str, region: &str, side_m: f64) -> Vec<u8> {
    bundle_bytes_with(rel_dir, region, side_m, &RegionOptions::default())
}

fn bundle_bytes_with(rel_dir: &str, region: &str, side_m: f64, options: &RegionOptions) -> Vec<u8> {
    let records = tile_records(rel_dir, region, side_m, options);
    let tiling = TilingInfo::new(side_m, DEFAULT_TILE_OVERLAP, 512);
    write_bundle(extractor().model(), &tiling, &records).unwrap()
}

/// The bundle records of the region in `rel_dir`, tiles of `side_m` metres.
fn tile_records(
    rel_dir: &str,
    region: &str,
    side_m: f64,
    options: &RegionOptions,
) -> Vec<TileInput> {
    let ex = extractor();
    let dir = data::data_dir().join(rel_dir);
    let folder = load_region_folder_with(&dir, options).unwrap();
    let tiling = TilingInfo::new(side_m, DEFAULT_TILE_OVERLAP, 512);
    let mut records = Vec::new();
    for (path, georef) in &folder.tiles {
        let bytes = std::fs::read(path).unwrap();
        let (img, nodata) = decode_reference_image(&bytes, "reference image").unwrap();
        records.extend(
            describe_reference_image(&ex, &img, nodata.as_ref(), georef, region, "t", &tiling)
                .unwrap(),
        );
    }
    records
}

fn brighton() -> &'static Localizer {
    static L: OnceLock<Localizer> = OnceLock::new();
    L.get_or_init(|| {
        localizer(&bundle_bytes("brighton-beach/reference", "brighton-beach", BRIGHTON_TILE_SIDE_M))
    })
}

fn localizer(bundle: &[u8]) -> Localizer {
    Localizer::new(extractor(), Bundle::from_bytes(bundle, &BundleLimits::default()).unwrap())
        .unwrap()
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
        assert_eq!(
            r.pose_model,
            PoseModel::Nadir,
            "{name}: a gimbal-nadir photo uses the nadir solver"
        );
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

/// A bundle of Brighton at [`BRIGHTON_TILE_SIDE_M`] and the OrthoLoC DOPs
/// (local metres) at 100 m, as the default bundle cuts them.
fn brighton_and_ortholoc_bundle() -> Vec<u8> {
    let local = RegionOptions { crs_override: Some(Crs::LocalMetric) };
    let mut records = tile_records(
        "brighton-beach/reference",
        "brighton-beach",
        BRIGHTON_TILE_SIDE_M,
        &RegionOptions::default(),
    );
    records.extend(tile_records("ortholoc-demo/reference", "ortholoc-demo", 100.0, &local));
    let mut tiling = TilingInfo::new(DEFAULT_TILE_SIDE_M, DEFAULT_TILE_OVERLAP, 512);
    tiling.region_sides_m.insert("brighton-beach".into(), vec![BRIGHTON_TILE_SIDE_M]);
    write_bundle(extractor().model(), &tiling, &records).unwrap()
}

/// A bundle whose regions were cut at different sides (Brighton at 40 m, the
/// OrthoLoC DOPs at 100 m) has two scale levels; a Brighton photo is brought
/// to each level's GSD, and with its footprint's level first (the default)
/// the 100 m views are only computed when the 40 m ones give no fix.
#[test]
fn a_bundle_of_two_tile_sides_matches_each_side_at_its_own_scale() {
    let loc = localizer(&brighton_and_ortholoc_bundle());
    let levels = loc.scale_levels_m();
    let input = f64::from(loc.extractor().input_size().0);
    assert_eq!(levels.len(), 2, "{levels:?}");
    assert!((levels[0] * input / BRIGHTON_TILE_SIDE_M - 1.0).abs() < 0.05, "{levels:?}");
    assert!((levels[1] * input / 100.0 - 1.0).abs() < 0.05, "{levels:?}");

    let bytes = data::read("brighton-beach/images/DJI_0033.JPG");
    let first =
        loc.locate(&bytes, &Limits::default(), &LocateOptions::default(), &mut Silent).unwrap();
    let mut every = LocateOptions::default();
    every.view.footprint_level_first = false;
    let all = loc.locate(&bytes, &Limits::default(), &every, &mut Silent).unwrap();
    for r in [&first, &all] {
        assert_eq!(r.status, LocateStatus::Localized, "{:?}", r.reason);
        assert!(r.gps_error_m.unwrap() <= MAX_TRUSTED_ERROR_M, "{:?}", r.gps_error_m);
        let g = r.photo_gsd_m.unwrap();
        for v in &r.views {
            let level = levels.iter().position(|l| (g / l / v.scale - 1.0).abs() < 1e-9);
            assert!(level.is_some(), "view scale {} is no level's", v.scale);
        }
    }
    let fine = |r: &skyloc::pipeline::localize::LocateReport| {
        r.views
            .iter()
            .filter(|v| (r.photo_gsd_m.unwrap() / levels[0] / v.scale - 1.0).abs() < 1e-9)
            .count()
    };
    assert_eq!(fine(&first), first.views.len(), "the 40 m level alone sufficed");
    assert_eq!(all.views.len(), 2 * fine(&all), "both levels, the same rotations each");
}

/// At the scale of fine tiles a photo is wider than the network input; its
/// covering describes all of it (keypoints across the whole width), one
/// crop's worth per crop, while a photo that fits gives exactly the single
/// view's features.
#[test]
fn a_photo_larger_than_the_input_is_described_whole() {
    let ex = extractor();
    let photo = skyloc::imagery::photo::decode_photo(
        &data::read("brighton-beach/images/DJI_0033.JPG"),
        &Limits::default(),
    )
    .unwrap();
    let (w, h) = photo.image.dimensions();
    let wide = View::new((w, h), ex.input_size(), 0.0959, 0.0).unwrap();
    let shrunk = ShrunkPhoto::new(&photo.image, wide.scale);
    let one = ex.describe_view(&shrunk, &wide, 1024).unwrap();
    let all = ex.describe_covering(&shrunk, &wide, 1024).unwrap();
    let span = |f: &skyloc::features::extractor::ImageFeatures| {
        let xs = f.keypoints.positions.iter().map(|p| p[0]);
        (xs.clone().fold(f64::INFINITY, f64::min), xs.fold(f64::NEG_INFINITY, f64::max))
    };
    let (a, b) = (span(&one), span(&all));
    println!(
        "centre view x {a:?}, {} keypoints; covering x {b:?}, {}",
        one.keypoints.len(),
        all.keypoints.len()
    );
    // The centre view sees photo x in about [832, 3167]; the covering nearly all of [0, 3999].
    assert!(a.0 > 700.0 && a.1 < 3300.0, "{a:?}");
    assert!(b.0 < 300.0 && b.1 > 3700.0, "{b:?}");
    assert!(all.keypoints.len() > one.keypoints.len() && all.keypoints.len() <= 2 * 1024);
    assert_eq!(all.keypoints.descriptors.len(), all.keypoints.len() * all.keypoints.dim);
    let norm: f32 = all.global.iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!((norm - 1.0).abs() < 1e-5, "{norm}");

    let fits = View::new((w, h), ex.input_size(), 0.038, 0.0).unwrap();
    let shrunk = ShrunkPhoto::new(&photo.image, fits.scale);
    assert_eq!(
        ex.describe_covering(&shrunk, &fits, 1024).unwrap(),
        ex.describe_view(&shrunk, &fits, 1024).unwrap()
    );
}

#[test]
fn a_photo_of_another_region_is_not_localized() {
    let bytes = data::read("aero-vloc-sample/queries/0.jpg");
    let r = brighton()
        .locate(&bytes, &Limits::default(), &LocateOptions::default(), &mut Silent)
        .unwrap();
    assert_eq!(r.status, LocateStatus::NotLocalized, "{r:?}");
    assert!(r.lat.is_none() && r.reason.is_some());
    assert_eq!(r.views.len(), DEFAULT_ROTATION_STEPS as usize, "no yaw prior: the rotation search");
}

#[test]
fn the_aero_vloc_query_is_not_placed_in_a_lookalike_street() {
    // Its own map, leaf-off satellite against a summer UAV frame: no method
    // we measured registers the two (models/README.md), and the suburb
    // repeats, so a tile 200 m away offers 20–30 consistent matches. The
    // honest answers are "not localized" or a fix near the true centre.
    let loc =
        localizer(&bundle_bytes("aero-vloc-sample/map", "aero-vloc-sample", DEFAULT_TILE_SIDE_M));
    let r = loc
        .locate(
            &data::read("aero-vloc-sample/queries/0.jpg"),
            &Limits::default(),
            &LocateOptions::default(),
            &mut Silent,
        )
        .unwrap();
    println!(
        "{:?} {} inliers, {} confirming tiles: {:?}",
        r.status, r.inliers, r.confirming_tiles, r.reason
    );
    if r.status == LocateStatus::Localized {
        let truth = LatLon { lat_deg: 55.542349, lon_deg: 38.246245 };
        let got = LatLon { lat_deg: r.lat.unwrap(), lon_deg: r.lon.unwrap() };
        let e = horizontal_distance_m(got, truth).unwrap();
        assert!(e <= MAX_TRUSTED_ERROR_M, "localized {e:.0} m from the image centre: {r:?}");
    }
}

#[test]
fn the_ortholoc_oblique_frame_is_localized_near_its_true_pose() {
    let options = RegionOptions { crs_override: Some(Crs::LocalMetric) };
    let bytes = bundle_bytes_with(
        "ortholoc-demo/reference",
        "ortholoc-demo",
        DEFAULT_TILE_SIDE_M,
        &options,
    );
    let loc = localizer(&bytes);
    let k = json_matrix(
        &data::read("ortholoc-demo/gt/urban_residential_intrinsics.json"),
        "intrinsics",
    );
    let pose =
        json_matrix(&data::read("ortholoc-demo/gt/urban_residential_extrinsics.json"), "pose_w2c");
    let mut opts = LocateOptions::default();
    opts.view.intrinsics = Some([k[0][0], k[1][1], k[0][2], k[1][2]]);
    let photo = data::read("ortholoc-demo/query/urban_residential.jpg");
    let r = loc.locate(&photo, &Limits::default(), &opts, &mut Silent).unwrap();
    assert_eq!(r.status, LocateStatus::Localized, "{r:?}");
    assert_eq!(r.pose_model, PoseModel::General, "no gimbal metadata: the 6-DoF solver");
    let rot: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| pose[i][j]));
    let t = [pose[0][3], pose[1][3], pose[2][3]];
    let p = r.position_crs.unwrap();
    let e = pose_error(
        [p.x, p.y, r.height_m.unwrap()],
        &r.rotation_w2c.unwrap(),
        camera_centre(&rot, &t),
        &rot,
    );
    println!("{} inliers, {} confirming tiles: {e:?}", r.inliers, r.confirming_tiles);
    assert!(e.horizontal_m <= MAX_ORTHOLOC_HORIZONTAL_ERROR_M, "{e:?}");
    assert!(e.rotation_deg <= MAX_ORTHOLOC_ROTATION_ERROR_DEG, "{e:?}");

    // Another region's tiles in the bundle shift the global ranks (and so how ties among
    // equally scored OrthoLoC tiles are broken) but not which tiles are pooled: the same pose.
    let both = localizer(&brighton_and_ortholoc_bundle());
    let q = both.locate(&photo, &Limits::default(), &opts, &mut Silent).unwrap();
    let names = |r: &skyloc::pipeline::localize::LocateReport| -> Vec<String> {
        let mut v: Vec<String> = r
            .top5
            .iter()
            .filter(|c| c.name.starts_with("ortholoc-demo"))
            .map(|c| c.name.clone())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&q), names(&r), "the same OrthoLoC tiles pooled");
    assert_eq!(
        (q.position_crs.map(|p| (p.x, p.y)), q.height_m, q.rotation_w2c, q.inliers),
        (r.position_crs.map(|p| (p.x, p.y)), r.height_m, r.rotation_w2c, r.inliers)
    );
}

/// The rows of the 2-D array `key` of a JSON object.
fn json_matrix(bytes: &[u8], key: &str) -> Vec<Vec<f64>> {
    let v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
    serde_json::from_value(v[key].clone()).unwrap()
}

#[test]
fn an_edge_photo_is_confirmed_by_its_neighbour_tiles_under_the_priors() {
    // DJI_0019 sees the orthophoto's edge: its neighbour tiles' free RANSAC settles on a
    // distorted affine, so only its own tile confirms the pose until the tiles are judged
    // by their best consensus under the recorded scale and yaw.
    let bytes = data::read("brighton-beach/images/DJI_0019.JPG");
    let loc = brighton();
    let mut off = LocateOptions::default();
    off.prior.rerank_prior = RerankPrior::Off;
    let free = loc.locate(&bytes, &Limits::default(), &off, &mut Silent).unwrap();
    assert_eq!(free.status, LocateStatus::NotLocalized);
    assert!(free.reason.as_deref().unwrap_or("").contains("confirm"), "{:?}", free.reason);
    assert_eq!(free.confirming_tiles, 1);
    let r = loc.locate(&bytes, &Limits::default(), &LocateOptions::default(), &mut Silent).unwrap();
    assert_eq!(r.status, LocateStatus::Localized, "{:?}", r.reason);
    assert!(r.confirming_tiles >= MIN_CONFIRMING_TILES);
    let e = r.gps_error_m.unwrap();
    assert!(e <= 5.0, "{e:.1} m from its GNSS");
    // The same pose (the same pooled inliers): only its confirmation changed.
    assert_eq!(r.inliers, free.inliers);
}

/// `bytes` of a DJI photo with its XMP relative altitude rewritten to `alt`
/// (same length, e.g. `"+28.00"` for `"+40.10"`); only the tag changes.
fn with_relative_altitude(bytes: &[u8], alt: &str) -> Vec<u8> {
    let key = b"RelativeAltitude=\"";
    let at = bytes.windows(key.len()).position(|w| w == key).expect("an XMP relative altitude");
    let start = at + key.len();
    let len = bytes[start..].iter().position(|&b| b == b'"').unwrap();
    assert_eq!(len, alt.len(), "same length, so no offset in the file moves");
    let mut out = bytes.to_vec();
    out[start..start + len].copy_from_slice(alt.as_bytes());
    out
}

#[test]
fn a_recorded_altitude_off_the_ground_height_refuses_the_fix_unless_the_veto_is_off() {
    let orig = data::read("brighton-beach/images/DJI_0033.JPG");
    // The take-off 12 m above this photo's ground: the tag says 28 m, the camera is 40 m up.
    let bytes = with_relative_altitude(&orig, "+28.00");
    let loc = brighton();
    let truth = loc.locate(&orig, &Limits::default(), &LocateOptions::default(), &mut Silent);
    let truth = truth.unwrap();
    assert_eq!(truth.status, LocateStatus::Localized);
    let vetoed =
        loc.locate(&bytes, &Limits::default(), &LocateOptions::default(), &mut Silent).unwrap();
    assert_eq!(vetoed.status, LocateStatus::NotLocalized);
    let reason = vetoed.reason.unwrap_or_default();
    assert!(reason.contains("recorded 28 m above take-off"), "{reason}");
    let mut opts = LocateOptions::default();
    opts.trust.height_veto = false;
    let r = loc.locate(&bytes, &Limits::default(), &opts, &mut Silent).unwrap();
    assert_eq!(r.status, LocateStatus::Localized, "{:?}", r.reason);
    let e = r.gps_error_m.unwrap();
    assert!(e <= MAX_TRUSTED_ERROR_M, "{e:.1} m from its GNSS");
    let h = r.height_m.unwrap();
    assert!((h - truth.height_m.unwrap()).abs() < 2.0, "height {h:.1} m");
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

/// The page's helpers compute a share of the network passes and tile
/// reranks from their byte encodings; the report must not change by a bit,
/// whatever their number. A photo with several views that is localized, one
/// that tries every view and is not, and an edge photo whose pose needs the
/// neighbour tiles' consensus under the priors.
#[test]
fn helpers_give_the_same_report_as_the_caller_alone() {
    for name in ["DJI_0024", "DJI_0018", "DJI_0019"] {
        let bytes = data::read(&format!("brighton-beach/images/{name}.JPG"));
        let (limits, opts) = (Limits::default(), LocateOptions::default());
        let alone = brighton().locate(&bytes, &limits, &opts, &mut Silent).unwrap();
        for helpers in [1, 2] {
            let loopback = LoopbackOffload::new(extractor(), helpers);
            let shared = block_on(brighton().locate_offloaded(
                &bytes,
                &limits,
                &opts,
                &mut Silent,
                Some(&loopback),
            ))
            .unwrap();
            assert!(loopback.batches() >= 2, "{name}: {} batches", loopback.batches());
            assert_eq!(shared, alone, "{name} with {helpers} helpers");
        }
    }
}

/// A photo that its recorded yaw's view does not localize is tried again with
/// both views (DJI_0024: its yaw tag is 180° off, localized; DJI_0018: not
/// localized either way). The second view set reuses the (view, tile) pairs
/// the first one scored; its report must equal that of the two views tried
/// at once, every pair scored afresh.
#[test]
fn a_later_view_set_reuses_the_earlier_scores_without_changing_the_report() {
    let limits = Limits::default();
    let staged = LocateOptions::default();
    let mut at_once = LocateOptions::default();
    at_once.view.yaw_first = false;
    for name in ["DJI_0024", "DJI_0018"] {
        let bytes = data::read(&format!("brighton-beach/images/{name}.JPG"));
        let a = brighton().locate(&bytes, &limits, &staged, &mut Silent).unwrap();
        let b = brighton().locate(&bytes, &limits, &at_once, &mut Silent).unwrap();
        assert_eq!(a.views.len(), 2, "{name}: {} views", a.views.len());
        assert_eq!(a, b, "{name}");
    }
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
    let bytes = bundle_bytes("brighton-beach/reference", "brighton-beach", DEFAULT_TILE_SIDE_M);
    let ok = Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap();
    assert_eq!(ok.len(), 4);
    assert!(ok.check_model(&skyloc::region::bundle::sha256_hex(b"another model")).is_err());
    let e = Bundle::from_bytes(&bytes[..bytes.len() - 100], &BundleLimits::default()).unwrap_err();
    assert!(e.to_string().contains("truncated"), "{e}");
    // A damaged byte in the middle lies in some tile's block: that tile is
    // refused when it is read, naming it.
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 1;
    let e = Bundle::from_bytes(&flipped, &BundleLimits::default())
        .and_then(|b| b.verify())
        .unwrap_err();
    assert!(e.to_string().contains("block checksum mismatch"), "{e}");
}

/// Transparent (alpha 0, no data) pixels give a tile no keypoints within the
/// margin. The Brighton orthophoto's own are a thin rim where the network
/// finds no keypoints anyway, so a white transparent square is cut into its
/// middle (in memory), like the outside of a survey; the check reads the
/// alpha channel directly, not the mask the bundle code builds, and the same
/// tiles without the mask do have keypoints there.
#[test]
fn transparent_reference_pixels_give_no_keypoints() {
    let ex = extractor();
    let dir = data::data_dir().join("brighton-beach/reference");
    let folder = load_region_folder_with(&dir, &RegionOptions::default()).unwrap();
    let (path, georef) = &folder.tiles[0];
    let mut rgba = image::open(path).unwrap().to_rgba8();
    for y in 80..140 {
        for x in 70..130 {
            rgba.put_pixel(x, y, image::Rgba([255, 255, 255, 0]));
        }
    }
    let mut png = std::io::Cursor::new(Vec::new());
    rgba.write_to(&mut png, image::ImageFormat::Png).unwrap();
    let (img, nodata) = decode_reference_image(png.get_ref(), "orthophoto").unwrap();
    assert!(nodata.is_some());
    let tiling = TilingInfo::new(DEFAULT_TILE_SIDE_M, DEFAULT_TILE_OVERLAP, 512);
    let near_nodata = |records: &[skyloc::region::bundle::TileInput]| {
        let mut near = 0;
        for r in records {
            let origin = r.georef.name.rsplit('@').next().unwrap();
            let (x0, y0) = origin.split_once(',').unwrap();
            let (x0, y0): (f64, f64) = (x0.parse().unwrap(), y0.parse().unwrap());
            let side = f64::from(r.georef.width.max(r.georef.height));
            let radius = NODATA_MARGIN_NET_PX * side / f64::from(ex.input_size().0);
            for p in &r.keypoints {
                let (cx, cy) = (p[0] + x0, p[1] + y0);
                let ys = (cy - radius).round().max(0.0) as u32..=((cy + radius).round() as u32);
                let hit = ys.into_iter().any(|y| {
                    let xs = (cx - radius).round().max(0.0) as u32..=((cx + radius).round() as u32);
                    xs.into_iter().any(|x| {
                        x < rgba.width() && y < rgba.height() && rgba.get_pixel(x, y)[3] == 0
                    })
                });
                near += usize::from(hit);
            }
        }
        near
    };
    let describe = |mask| describe_reference_image(&ex, &img, mask, georef, "b", "o", &tiling);
    let masked = describe(nodata.as_ref()).unwrap();
    let unmasked = describe(None).unwrap();
    assert_eq!(masked.len(), unmasked.len(), "a 60 x 60 px hole leaves every tile");
    assert!(masked.iter().map(|r| r.keypoints.len()).sum::<usize>() > 100);
    assert_eq!(near_nodata(&masked), 0);
    assert!(near_nodata(&unmasked) > 0, "without the mask the hole has keypoints");
}

//! The `skyloc` binary as a user runs it: real photos, real reference
//! folders, bad input, and the `pnp` tool on a known camera.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;
use data::data_dir;

use std::process::{Command, Output};

use skyloc::geo::projection::{LatLon, LocalFrame};
use skyloc::geometry::pnp::Pose;
use skyloc::imagery::camera::Camera;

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
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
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
    let out = skyloc(
        &["region", ref_dir.to_str().unwrap(), "--photos", photo.to_str().unwrap(), "--json"],
        None,
    );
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
    let req = serde_json::json!({"image_size": [1200, 900], "hfov_deg": 70.0, "points": points})
        .to_string();
    let out = skyloc(&["pnp", "-", "--json"], Some(&req));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let v = json(&out);
    assert_eq!(v["status"], "localized", "{v}");
    let got =
        LatLon { lat_deg: v["lat_deg"].as_f64().unwrap(), lon_deg: v["lon_deg"].as_f64().unwrap() };
    let en = frame.latlon_to_local(got).unwrap();
    assert!((en[0] - 12.0).abs() < 1e-3 && (en[1] + 7.0).abs() < 1e-3, "{en:?}");
    assert!((v["height_m"].as_f64().unwrap() - 80.0).abs() < 1e-3);
    assert!((v["heading_deg"].as_f64().unwrap() - 90.0).abs() < 1e-3, "{v}");
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("skyloc-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn model() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/models/skyloc.onnx").to_owned()
}

/// `skyloc bundle REFS [extra...] --model M --out OUT --json`, which must succeed; its JSON.
fn bundle(refs: &std::path::Path, extra: &[&str], out: &std::path::Path) -> serde_json::Value {
    let mut args = vec!["bundle", refs.to_str().unwrap()];
    args.extend_from_slice(extra);
    let m = model();
    args.extend(["--model", m.as_str(), "--out", out.to_str().unwrap(), "--json"]);
    let o = skyloc(&args, None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    json(&o)
}

/// `--tile-side-m auto` (the default) cuts at the short side of the
/// photos' ground footprint when photos are given (Brighton's DJI photos from
/// 40 m up see 68 m × 38 m: 40 m tiles, 5 × 5 over the 106 m orthophoto), and
/// at 40, 100 and 250 m at once without them (25 + 2 × 2 + 1 tiles).
#[test]
fn the_automatic_tile_side_follows_the_photos_footprint_or_cuts_several_sides() {
    let dir = temp_dir("auto-side");
    let refs = data_dir().join("brighton-beach/reference");
    let photos = data_dir().join("brighton-beach/images");
    let p = photos.to_str().unwrap();
    let v = bundle(&refs, &["--photos", p, "--max-keypoints", "64"], &dir.join("a.skyb"));
    assert_eq!(v["tiles"], 25, "{v}");
    let sides = &v["tile_sides"][0];
    assert_eq!(sides["sides_m"], serde_json::json!([40.0]), "{v}");
    assert_eq!(sides["auto"], serde_json::json!({"basis": "photos", "photos": 12, "offered": 12}));
    let v = bundle(&refs, &["--tile-side-m", "auto", "--max-keypoints", "64"], &dir.join("b.skyb"));
    assert_eq!(v["tiles"], 25 + 4 + 1, "{v}");
    assert_eq!(v["tile_sides"][0]["sides_m"], serde_json::json!([40.0, 100.0, 250.0]), "{v}");
    assert_eq!(v["tile_sides"][0]["auto"]["basis"], "default", "{v}");
    assert_eq!(
        v["tiling"]["region_sides_m"]["brighton-beach"],
        serde_json::json!([40.0, 100.0, 250.0])
    );
    let v = bundle(
        &refs,
        &["--tile-side-m", "60", "--photos", p, "--max-keypoints", "64"],
        &dir.join("c.skyb"),
    );
    assert_eq!(v["tile_sides"][0]["sides_m"], serde_json::json!([60.0]), "{v}");
    assert!(v["tile_sides"][0]["auto"].is_null(), "{v}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A build of more than `--part-tiles` tiles is made in parts kept in
/// `OUT.parts/`: killed after its second part, the same command resumes from
/// the parts and writes the bytes of a one-pass build; parts made for
/// another plan (other options) are not reused.
#[test]
fn an_interrupted_build_resumes_from_its_parts() {
    let dir = temp_dir("resume");
    let refs = data_dir().join("brighton-beach/reference");
    let opts = ["--tile-side-m", "40", "--max-keypoints", "64", "--part-tiles", "8"];
    bundle(
        &refs,
        &["--tile-side-m", "40", "--max-keypoints", "64", "--part-tiles", "0"],
        &dir.join("one.skyb"),
    );
    let out = dir.join("parts.skyb");
    let parts = dir.join("parts.skyb.parts");
    let m = model();
    let mut args = vec!["bundle", refs.to_str().unwrap()];
    args.extend_from_slice(&opts);
    args.extend(["--model", m.as_str(), "--out", out.to_str().unwrap()]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_skyloc"))
        .args(&args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let second = parts.join("part-00002-of-00004.skyb");
    let start = std::time::Instant::now();
    while !second.exists() && start.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(second.exists() && !out.exists(), "the build was not cut short after its second part");
    let run = || Command::new(env!("CARGO_BIN_EXE_skyloc")).args(&args).output().unwrap();
    let o = run();
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success());
    assert!(
        said.contains("resuming: ") && said.contains(" of 4 parts are already built"),
        "{said}"
    );
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(dir.join("one.skyb")).unwrap());
    assert!(!parts.exists(), "the parts folder is removed once merged");
    // Parts of another plan are built again, not reused.
    std::fs::create_dir_all(&parts).unwrap();
    std::fs::write(parts.join("plan.json"), "another plan").unwrap();
    let o = run();
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && !said.contains("resuming"), "{said}");
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(dir.join("one.skyb")).unwrap());
    std::fs::remove_dir_all(&dir).ok();
}

/// `--shard K/N` builds part K of the planned tiles; `--merge` joins the
/// parts, in order, into the bytes one build writes.
#[test]
fn sharded_builds_merge_into_the_one_shot_bundle() {
    let dir = temp_dir("shards");
    let refs = data_dir().join("brighton-beach/reference");
    let opts = ["--tile-side-m", "40", "--max-keypoints", "64"];
    bundle(&refs, &opts, &dir.join("whole.skyb"));
    let mut parts = Vec::new();
    for k in 1..=3 {
        let part = dir.join(format!("part{k}.skyb"));
        let shard = format!("{k}/3");
        let v = bundle(&refs, &[&opts[..], &["--shard", &shard]].concat(), &part);
        assert_eq!(v["part"], shard.as_str(), "{v}");
        parts.push(part.to_str().unwrap().to_owned());
    }
    let merged = dir.join("merged.skyb");
    let mut args = vec!["bundle", "--merge"];
    args.extend(parts.iter().map(String::as_str));
    args.extend(["--out", merged.to_str().unwrap(), "--json"]);
    let o = skyloc(&args, None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(json(&o)["tiles"], 25);
    assert_eq!(std::fs::read(&merged).unwrap(), std::fs::read(dir.join("whole.skyb")).unwrap());
    let (code, _, error) = error_of(&skyloc(
        &[
            "bundle",
            refs.to_str().unwrap(),
            "--shard",
            "4/3",
            "--out",
            dir.join("x.skyb").to_str().unwrap(),
            "--json",
        ],
        None,
    ));
    assert_eq!(code, Some(1), "{error}");
    assert!(error.contains("--shard"), "{error}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A Brighton bundle built by the CLI into `dir`.
fn brighton_bundle(dir: &std::path::Path) -> String {
    let out = dir.join("brighton.skyb");
    let v = bundle(&data_dir().join("brighton-beach/reference"), &["--tile-side-m", "100"], &out);
    assert_eq!(v["tiles"], 4);
    assert_eq!(v["model"]["descriptor_dim"], 128);
    out.to_str().unwrap().to_owned()
}

/// `--threads` spreads the rerank over cores; the report (timings aside) is
/// the same for any count: the tiles are scored independently and gathered
/// in rank order.
#[test]
fn locate_gives_the_same_report_for_any_thread_count() {
    let dir = temp_dir("threads");
    let out = dir.join("b.skyb");
    bundle(&data_dir().join("brighton-beach/reference"), &["--tile-side-m", "40"], &out);
    let photo = data_dir().join("brighton-beach/images/DJI_0024.JPG");
    let run = |threads: &str| {
        let args = ["locate", photo.to_str().unwrap(), "--bundle", out.to_str().unwrap()];
        let o = skyloc(
            &[&args[..], &["--model", &model(), "--json", "--threads", threads]].concat(),
            None,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
        let mut v = json(&o);
        v.as_object_mut().unwrap().remove("timings_ms");
        v
    };
    let one = run("1");
    assert_eq!(one["status"], "localized", "{one}");
    assert_eq!(run("3"), one);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bundle_then_locate_prints_the_documented_json_and_a_damaged_bundle_is_refused() {
    let dir = temp_dir("locate");
    let bundle = brighton_bundle(&dir);
    let photo = data_dir().join("brighton-beach/images/DJI_0033.JPG");
    let o = skyloc(
        &["locate", photo.to_str().unwrap(), "--bundle", &bundle, "--model", &model(), "--json"],
        None,
    );
    assert!(o.status.success());
    let v = json(&o);
    for key in [
        "status",
        "lat",
        "lon",
        "height_m",
        "heading_deg",
        "inliers",
        "covariance_m2",
        "top5",
        "global_top50",
        "timings_ms",
        "photo_gps",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert!(["localized", "not_localized"].contains(&v["status"].as_str().unwrap()));
    assert_eq!(v["global_top50"].as_array().unwrap().len(), 4, "a 4-tile bundle retrieves all 4");
    assert!(v["timings_ms"]["total"].as_f64().unwrap() > 0.0);

    // The four Brighton tiles overlap: without the merge, a photo keypoint matched in several
    // of them is several correspondences; with it (the default) one.
    let model_path = model();
    let locate = |extra: &[&str]| {
        let mut args = vec![
            "locate",
            photo.to_str().unwrap(),
            "--bundle",
            &bundle,
            "--model",
            &model_path,
            "--json",
        ];
        args.extend_from_slice(extra);
        skyloc(&args, None)
    };
    let o = locate(&["--merge-radius-m", "0", "--no-pose-prior"]);
    assert!(o.status.success());
    let unmerged = json(&o)["correspondences"].as_u64().unwrap();
    let merged = v["correspondences"].as_u64().unwrap();
    assert!(merged < unmerged, "merged {merged} vs unmerged {unmerged}");
    for bad in ["--merge-radius-m=-1", "--merge-radius-m=NaN"] {
        let o = locate(&[bad]);
        assert_eq!(o.status.code(), Some(1), "{bad}");
        assert_eq!(json(&o)["kind"], "bad_input");
    }

    // Distortion coefficients after the intrinsics: a model that folds inside the photo,
    // and a list OpenCV does not define, are refused before any work.
    for (bad, why) in [
        ("--intrinsics=2340,2340,1999.5,1124.5,-0.9,0,0,0", "folds"),
        ("--intrinsics=2340,2340,1999.5,1124.5,0.1,0.2,0.3", "give 4, 5 or 8"),
    ] {
        let o = locate(&[bad]);
        assert_eq!(o.status.code(), Some(1), "{bad}");
        let v = json(&o);
        assert_eq!(v["kind"], "bad_input", "{v}");
        assert!(v["error"].as_str().unwrap().contains(why), "{bad}: {v}");
    }

    let bytes = std::fs::read(&bundle).unwrap();
    let cut = dir.join("cut.skyb");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let o = skyloc(
        &[
            "locate",
            photo.to_str().unwrap(),
            "--bundle",
            cut.to_str().unwrap(),
            "--model",
            &model(),
            "--json",
        ],
        None,
    );
    assert_eq!(o.status.code(), Some(1));
    let v = json(&o);
    assert_eq!(v["status"], "error");
    assert!(v["error"].as_str().unwrap().contains("region bundle"), "{v}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn match_recovers_a_known_translation() {
    let dir = temp_dir("match");
    let img = image::open(data_dir().join("aero-vloc-sample/map/0.png")).unwrap().to_rgb8();
    let a = image::imageops::crop_imm(&img, 300, 400, 448, 448).to_image();
    let b = image::imageops::crop_imm(&img, 340, 424, 448, 448).to_image();
    let (pa, pb) = (dir.join("a.png"), dir.join("b.png"));
    a.save(&pa).unwrap();
    b.save(&pb).unwrap();
    let png = dir.join("m.png");
    let o = skyloc(
        &[
            "match",
            pa.to_str().unwrap(),
            pb.to_str().unwrap(),
            "--onnx",
            &model(),
            "--model",
            "similarity",
            "--png",
            png.to_str().unwrap(),
            "--json",
        ],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let v = json(&o);
    let n = v["inlier_count"].as_u64().unwrap();
    assert_eq!(n as usize, v["inliers"].as_array().unwrap().len());
    assert!(n >= 10, "{n} inliers on a pure translation");
    let t: Vec<f64> =
        v["transform"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    // B = A − (40, 24): the centre of A lands 40 px left, 24 px up in B.
    let (x, y) = (223.5, 223.5);
    let w = t[6] * x + t[7] * y + t[8];
    let (bx, by) = ((t[0] * x + t[1] * y + t[2]) / w, (t[3] * x + t[4] * y + t[5]) / w);
    println!("centre maps to ({bx:.2}, {by:.2}), expected (183.5, 199.5); {n} inliers");
    assert!((bx - 183.5).abs() < 3.0 && (by - 199.5).abs() < 3.0, "({bx}, {by})");
    assert!(image::open(&png).is_ok());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_reports_rows_recall_and_errors_for_every_query() {
    let dir = temp_dir("eval");
    let bundle = brighton_bundle(&dir);
    let csv = data_dir().join("brighton-beach/ground_truth.csv");
    let rows = dir.join("rows.csv");
    let o = skyloc(
        &[
            "eval",
            "--queries",
            csv.to_str().unwrap(),
            "--bundle",
            &bundle,
            "--model",
            &model(),
            "--csv",
            rows.to_str().unwrap(),
            "--json",
        ],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let v = json(&o);
    assert_eq!(v["queries"].as_array().unwrap().len(), 12);
    assert_eq!(v["error"]["queries"], 12);
    // 4 overlapping 100 m tiles cover the 106 m orthophoto, their centres within 6 m of
    // (576720, 5188170) UTM 15N: every query but DJI_0018 (54 m west of them, off the
    // orthophoto) has one within 50 m, so recall@5 at 50 m is 11/12 whatever the ranking.
    assert_eq!(v["recall"]["global@50m"][1], 11.0 / 12.0, "{}", v["recall"]);
    assert_eq!(std::fs::read_to_string(&rows).unwrap().lines().count(), 13);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_reads_easting_northing_csvs_with_a_zone_like_latitude_longitude_ones() {
    let dir = temp_dir("eval-en");
    let bundle = brighton_bundle(&dir);
    let gt = std::fs::read_to_string(data_dir().join("brighton-beach/ground_truth.csv")).unwrap();
    let header: Vec<&str> = gt.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (name, lat, lon, e, n) = (
        col("filename"),
        col("latitude"),
        col("longitude"),
        col("utm15n_easting"),
        col("utm15n_northing"),
    );
    let (mut ll, mut en) =
        (String::from("name,latitude,longitude\n"), String::from("name,easting,northing\n"));
    for line in gt.lines().skip(1).take(3) {
        let f: Vec<&str> = line.split(',').collect();
        ll += &format!("{},{},{}\n", f[name], f[lat], f[lon]);
        en += &format!("{},{},{}\n", f[name], f[e], f[n]);
    }
    let (pll, pen) = (dir.join("ll.csv"), dir.join("en.csv"));
    std::fs::write(&pll, ll).unwrap();
    std::fs::write(&pen, en).unwrap();
    let images = data_dir().join("brighton-beach/images");
    let m = model();
    let eval = |csv: &std::path::Path, zone: Option<&str>| {
        let mut args = vec![
            "eval",
            "--queries",
            csv.to_str().unwrap(),
            "--images",
            images.to_str().unwrap(),
            "--bundle",
            &bundle,
            "--model",
            &m,
            "--json",
        ];
        args.extend(zone.map(|z| ["--zone", z]).into_iter().flatten());
        skyloc(&args, None)
    };
    let run = |csv: &std::path::Path, zone: Option<&str>| {
        let o = eval(csv, zone);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
        json(&o)
    };
    let (a, b) = (run(&pll, None), run(&pen, Some("15N")));
    assert_eq!(a["recall"], b["recall"]);
    assert_eq!(a["queries"].as_array().unwrap().len(), 3);
    let o = eval(&pen, None);
    assert_eq!(o.status.code(), Some(1), "easting/northing without --zone is refused");
    std::fs::remove_dir_all(&dir).ok();
}

/// OrthoLoC's DOP GeoTIFFs (JPEG-compressed, local metres tagged EPSG:4326)
/// become a bundle with `--crs LOCAL`; its oblique query is located with the
/// calibrated intrinsics and compared with the 6-DoF ground truth. The true
/// centre printed must be `−Rᵀt` of the extrinsics file (the dataset README
/// derives (−61.81, −16.03, 83.17) m independently); a fix, if one is made, is
/// in local metres (no latitude/longitude) and must be near the true centre.
#[test]
fn ortholoc_pose_is_compared_with_its_ground_truth_in_local_metres() {
    let dir = temp_dir("ortholoc");
    let root = data_dir().join("ortholoc-demo");
    let out = dir.join("ortholoc.skyb");
    let v = bundle(&root.join("reference"), &["--crs", "LOCAL", "--tile-side-m", "100"], &out);
    // Two 1024² DOPs of 185.9 m, 100 m tiles at 50 m steps: 3 × 3 each.
    assert_eq!(v["tiles"], 18);

    let gt = root.join("gt");
    let o = skyloc(
        &[
            "locate",
            root.join("query/urban_residential.jpg").to_str().unwrap(),
            "--bundle",
            out.to_str().unwrap(),
            "--model",
            &model(),
            "--intrinsics",
            gt.join("urban_residential_intrinsics.json").to_str().unwrap(),
            "--pose-gt",
            gt.join("urban_residential_extrinsics.json").to_str().unwrap(),
            "--json",
        ],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let v = json(&o);
    assert_eq!(v["intrinsics"], "given");
    assert!((v["camera"]["fx"].as_f64().unwrap() - 772.4036).abs() < 1e-3, "{v}");
    let c: Vec<f64> =
        v["true_centre"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    for (got, want) in c.iter().zip([-61.81, -16.03, 83.17]) {
        assert!((got - want).abs() < 0.01, "true centre {c:?}");
    }
    assert!(v["lat"].is_null() && v["lon"].is_null(), "a local frame has no lat/lon: {v}");
    match v["status"].as_str().unwrap() {
        "localized" => {
            assert_eq!(v["position_crs"]["crs"], "LOCAL");
            let e = &v["pose_error"];
            assert!(e["horizontal_m"].as_f64().unwrap() <= 25.0, "a wrong fix: {e}");
        }
        "not_localized" => assert!(v["pose_error"].is_null(), "{v}"),
        s => panic!("status {s}"),
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `--tile-side-m FOLDER=SIDE,SIDE` cuts that folder at both sides (a
/// multi-scale region) and records it in the bundle's tiling; bad values and
/// unknown folders are refused. OrthoLoC's two 1024² DOPs of 185.9 m: 100 m
/// tiles at 50 m steps are 3 × 3 per DOP, 150 m tiles 2 × 2.
#[test]
fn tile_sides_are_set_per_folder_and_several_make_a_region_multi_scale() {
    let dir = temp_dir("sides");
    let refs = data_dir().join("ortholoc-demo/reference");
    let out = dir.join("multi.skyb");
    let side = format!("{}=100,150", refs.display());
    let v = bundle(&refs, &["--crs", "LOCAL", "--tile-side-m", &side], &out);
    assert_eq!(v["tiles"], 18 + 8, "{v}");
    assert_eq!(v["tiling"]["region_sides_m"]["ortholoc-demo"], serde_json::json!([100.0, 150.0]));
    let plain = bundle(&refs, &["--crs", "LOCAL", "--tile-side-m", "150"], &dir.join("p.skyb"));
    assert_eq!(plain["tiles"], 8, "{plain}");
    for bad in ["0", "50,50", "fifty", "/no/such/folder=50"] {
        let o = skyloc(
            &[
                "bundle",
                refs.to_str().unwrap(),
                "--crs",
                "LOCAL",
                "--tile-side-m",
                bad,
                "--model",
                &model(),
                "--out",
                dir.join("bad.skyb").to_str().unwrap(),
                "--json",
            ],
            None,
        );
        assert_eq!(o.status.code(), Some(1), "--tile-side-m {bad} is refused");
        let v = json(&o);
        assert!(v["error"].as_str().unwrap().contains("--tile-side-m"), "{bad}: {v}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

// ---- Hostile input: bounded reads, outputs that would replace inputs, query names,
// ---- PnP iteration bounds, multi-photo `locate` past a bad photo.

/// [`skyloc`] that fails the test instead of waiting past `secs` seconds
/// (a hang, or a read that grows without bound).
fn skyloc_within(secs: u64, args: &[&str], stdin: Option<&str>) -> Output {
    use std::io::Write;
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_skyloc"));
    cmd.args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    let mut child = cmd.spawn().expect("run skyloc");
    if let Some(text) = stdin {
        child.stdin.take().expect("stdin").write_all(text.as_bytes()).expect("write stdin");
    }
    drop(child.stdin.take());
    let start = std::time::Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > std::time::Duration::from_secs(secs) {
            child.kill().ok();
            child.wait().ok();
            panic!("skyloc {args:?} ran for more than {secs} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().expect("skyloc output")
}

/// `path` made a sparse file of `len` bytes: no disk and no memory used, and
/// reading it whole would need `len` bytes of memory.
fn sparse_file(path: &std::path::Path, len: u64) {
    std::fs::File::create(path).unwrap().set_len(len).unwrap();
}

/// A terabyte: reading it whole fails to allocate; refused from its length it costs nothing.
const TIB: u64 = 1 << 40;

/// The JSON error object of a failed run: its exit status, kind and message.
fn error_of(o: &Output) -> (Option<i32>, String, String) {
    let v = json(o);
    assert_eq!(v["status"], "error", "{v}");
    (
        o.status.code(),
        v["kind"].as_str().unwrap().to_owned(),
        v["error"].as_str().unwrap().to_owned(),
    )
}

/// A folder holding one small georeferenced PNG (`tile.png` + `tile.json`,
/// 0.5 m pixels in UTM 15N); returns the folder and the PNG.
fn small_region(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let refs = dir.join("refs");
    std::fs::create_dir_all(&refs).unwrap();
    let img =
        image::RgbImage::from_fn(96, 96, |x, y| image::Rgb([(x * 2) as u8, (y * 2) as u8, 7]));
    let png = refs.join("tile.png");
    img.save(&png).unwrap();
    std::fs::write(
        refs.join("tile.json"),
        r#"{"crs": "EPSG:32615", "origin_x": 576700.0, "origin_y": 5188200.0, "pixel_width": 0.5, "pixel_height": 0.5}"#,
    )
    .unwrap();
    (refs, png)
}

#[test]
fn a_photo_over_the_byte_limit_is_refused_from_its_length() {
    let dir = temp_dir("huge-photo");
    let huge = dir.join("huge.jpg");
    sparse_file(&huge, TIB);
    let o = skyloc_within(30, &["photo", huge.to_str().unwrap(), "--json"], None);
    std::fs::remove_dir_all(&dir).ok();
    let (code, kind, error) = error_of(&o);
    assert_eq!((code, kind.as_str()), (Some(1), "limits"), "{error}");
    assert!(error.contains(&format!("photo bytes: {TIB} is more than the limit")), "{error}");
}

#[test]
fn a_photo_that_never_ends_is_refused_at_the_limit() {
    let o = skyloc_within(60, &["photo", "/dev/zero", "--json"], None);
    let (code, kind, error) = error_of(&o);
    assert_eq!((code, kind.as_str()), (Some(1), "limits"), "{error}");
    assert!(error.contains("/dev/zero: photo bytes"), "{error}");
}

#[test]
fn a_bundle_over_the_byte_limit_is_refused_from_its_length() {
    // A version-1 bundle is read whole, so its length is checked first; a file that is no
    // bundle at all is refused by its first bytes. Neither is read (1 TiB, sparse).
    use std::io::Write;
    let dir = temp_dir("huge-bundle");
    let photo = data_dir().join("brighton-beach/images/DJI_0033.JPG");
    let run = |bundle: &std::path::Path| {
        let args = ["locate", photo.to_str().unwrap(), "--bundle", bundle.to_str().unwrap()];
        let m = model();
        let o = skyloc_within(60, &[&args[..], &["--model", &m, "--json"]].concat(), None);
        error_of(&o)
    };
    let v1 = dir.join("huge-v1.skyb");
    sparse_file(&v1, TIB);
    let mut f = std::fs::OpenOptions::new().write(true).open(&v1).unwrap();
    f.write_all(b"SKYLOCB\0\x01\0\0\0").unwrap();
    drop(f);
    let (code, kind, error) = run(&v1);
    assert_eq!((code, kind.as_str()), (Some(1), "limits"), "{error}");
    assert!(error.contains(&format!("{TIB} is more than the limit")), "{error}");
    let zeros = dir.join("huge-zeros.skyb");
    sparse_file(&zeros, TIB);
    let (code, kind, error) = run(&zeros);
    assert_eq!((code, kind.as_str()), (Some(1), "bad_input"), "{error}");
    assert!(error.contains("not a skyloc region bundle"), "{error}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_huge_index_file_is_refused_and_a_long_line_is_not_echoed() {
    let dir = temp_dir("huge-index");
    let (refs, _) = small_region(&dir);
    let index = refs.join("map.csv");
    sparse_file(&index, TIB);
    let o = skyloc_within(30, &["region", refs.to_str().unwrap(), "--json"], None);
    let (code, kind, error) = error_of(&o);
    assert_eq!((code, kind.as_str()), (Some(1), "limits"), "{error}");
    assert!(error.contains("map.csv"), "{error}");

    // One 1 MB header line without the columns: the error names what is missing and
    // quotes at most the start of the line.
    let line = "x".repeat(1 << 20);
    std::fs::write(&index, format!("{line}\n")).unwrap();
    let o = skyloc_within(30, &["region", refs.to_str().unwrap(), "--json"], None);
    std::fs::remove_dir_all(&dir).ok();
    let (code, _, error) = error_of(&o);
    assert_eq!(code, Some(1), "{error}");
    assert!(error.contains("no filename column"), "{error}");
    assert!(error.len() < 500, "{} characters of error", error.len());
}

#[test]
fn pnp_iteration_counts_past_their_bounds_are_refused_by_name() {
    let mut points = Vec::new();
    for i in 0..20 {
        let px = [100.0 + 50.0 * (i % 5) as f64, 100.0 + 60.0 * (i / 5) as f64];
        let ll = [55.5423 + 1e-5 * (i / 5) as f64, 38.2462 + 1e-5 * (i % 5) as f64];
        points.push(serde_json::json!({"px": px, "lat": ll[0], "lon": ll[1]}));
    }
    for field in ["lm_max_iterations", "max_iterations", "min_iterations"] {
        let req = serde_json::json!({
            "image_size": [1200, 900], "hfov_deg": 70.0, "points": points,
            "params": {"pnp": {field: u32::MAX}},
        })
        .to_string();
        let o = skyloc_within(30, &["pnp", "-", "--json"], Some(&req));
        let (code, kind, error) = error_of(&o);
        assert_eq!((code, kind.as_str()), (Some(1), "bad_input"), "{field}: {error}");
        assert!(error.contains(&format!("PnP parameter {field}")), "{error}");
    }
}

#[test]
fn an_output_onto_an_input_is_refused() {
    let dir = temp_dir("overwrite");
    let (refs, png) = small_region(&dir);
    let original = std::fs::read(&png).unwrap();
    let m = model();
    let bundle_to = |out: &std::path::Path| {
        skyloc_within(
            60,
            &[
                "bundle",
                refs.to_str().unwrap(),
                "--model",
                &m,
                "--out",
                out.to_str().unwrap(),
                "--json",
            ],
            None,
        )
    };
    // The source image itself, a new file in the input folder, and a hard link to the image.
    let link = dir.join("link.png");
    std::fs::hard_link(&png, &link).unwrap();
    for out in [png.clone(), refs.join("new.skyb"), link.clone()] {
        let (code, kind, error) = error_of(&bundle_to(&out));
        assert_eq!((code, kind.as_str()), (Some(1), "bad_input"), "{}: {error}", out.display());
        assert!(error.contains("--out") && error.contains("would replace"), "{error}");
    }
    assert_eq!(std::fs::read(&png).unwrap(), original, "the image is untouched");

    // `match --png` onto one of the images it matches.
    let o = skyloc_within(
        60,
        &[
            "match",
            png.to_str().unwrap(),
            link.to_str().unwrap(),
            "--onnx",
            &m,
            "--png",
            png.to_str().unwrap(),
            "--json",
        ],
        None,
    );
    let (code, _, error) = error_of(&o);
    assert_eq!(code, Some(1), "{error}");
    assert!(error.contains("--png") && error.contains("would replace"), "{error}");
    assert_eq!(std::fs::read(&png).unwrap(), original, "the image is untouched");

    // `eval --csv` onto `--queries`: refused before the bundle is even opened.
    let queries = dir.join("queries.csv");
    let csv = "name,latitude,longitude\nDJI_0033.JPG,46.8428,-91.9941\n";
    std::fs::write(&queries, csv).unwrap();
    let images = data_dir().join("brighton-beach/images");
    let o = skyloc_within(
        60,
        &[
            "eval",
            "--queries",
            queries.to_str().unwrap(),
            "--images",
            images.to_str().unwrap(),
            "--bundle",
            dir.join("absent.skyb").to_str().unwrap(),
            "--model",
            &m,
            "--csv",
            queries.to_str().unwrap(),
            "--json",
        ],
        None,
    );
    let (code, _, error) = error_of(&o);
    assert_eq!(code, Some(1), "{error}");
    assert!(error.contains("--csv") && error.contains("would replace"), "{error}");
    assert_eq!(std::fs::read_to_string(&queries).unwrap(), csv);
    std::fs::remove_dir_all(&dir).ok();
}

/// `skyloc eval` of `csv` (written to `dir/queries.csv`) with photos in `images`.
fn eval_csv(dir: &std::path::Path, csv: &str, images: &std::path::Path, bundle: &str) -> Output {
    let queries = dir.join("queries.csv");
    std::fs::write(&queries, csv).unwrap();
    skyloc_within(
        300,
        &[
            "eval",
            "--queries",
            queries.to_str().unwrap(),
            "--images",
            images.to_str().unwrap(),
            "--bundle",
            bundle,
            "--model",
            &model(),
            "--json",
        ],
        None,
    )
}

#[test]
fn query_names_must_stay_inside_the_images_folder() {
    let dir = temp_dir("query-names");
    let images = dir.join("images");
    std::fs::create_dir_all(&images).unwrap();
    let absent = dir.join("absent.skyb");
    let absent = absent.to_str().unwrap();
    for name in ["../../etc/passwd", "/etc/passwd", "images/../../x.jpg"] {
        let csv = format!("name,latitude,longitude\n{name},46.8428,-91.9941\n");
        let (code, kind, error) = error_of(&eval_csv(&dir, &csv, &images, absent));
        assert_eq!((code, kind.as_str()), (Some(1), "bad_input"), "{name}: {error}");
        assert!(error.contains("not a plain relative path"), "{name}: {error}");
    }
    // A symbolic link out of the folder.
    let outside = dir.join("outside.jpg");
    std::fs::write(&outside, "a file beside the images folder").unwrap();
    std::os::unix::fs::symlink(&outside, images.join("link.jpg")).unwrap();
    let csv = "name,latitude,longitude\nlink.jpg,46.8428,-91.9941\n";
    let (code, _, error) = error_of(&eval_csv(&dir, csv, &images, absent));
    assert_eq!(code, Some(1), "{error}");
    assert!(error.contains("resolves outside the images folder"), "{error}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_byte_order_mark_before_the_query_csv_header_is_ignored() {
    let dir = temp_dir("bom");
    let images = dir.join("images");
    std::fs::create_dir_all(&images).unwrap();
    // The header is read (its name column found) when the row's name is checked.
    let csv = "\u{feff}name,latitude,longitude\n../x.jpg,46.8428,-91.9941\n";
    let (_, _, error) = error_of(&eval_csv(&dir, csv, &images, "absent.skyb"));
    std::fs::remove_dir_all(&dir).ok();
    assert!(error.contains("not a plain relative path"), "{error}");
}

#[test]
fn an_undecodable_query_is_reported_without_its_bytes() {
    let dir = temp_dir("query-bytes");
    let images = dir.join("images");
    std::fs::create_dir_all(&images).unwrap();
    std::fs::write(
        images.join("junk.jpg"),
        [0x00u8, 0x13, 0x37, 0xc0, 0xff, 0xee, 0x42, 0x99, 1, 2],
    )
    .unwrap();
    let csv = "name,latitude,longitude\njunk.jpg,46.8428,-91.9941\n";
    let o = eval_csv(&dir, csv, &images, &brighton_bundle(&dir));
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(o.status.code(), Some(1), "a query failed");
    let v = json(&o);
    let row = &v["queries"][0];
    assert_eq!((&row["name"], &row["status"]), (&"junk.jpg".into(), &"error".into()), "{row}");
    let error = row["reason"].as_str().unwrap();
    assert!(error.contains("junk.jpg") && error.contains("not a JPEG or PNG"), "{error}");
    let out = String::from_utf8_lossy(&o.stdout);
    for shown in ["13 37", "c0 ff ee", "13", "ee"] {
        assert!(!out.contains(&format!(" {shown} ")), "echoes the bytes: {out}");
    }
}

/// `eval` goes on past a query whose photo is missing: that row is an error
/// (a miss for recall and the statistics), the others are located, and the
/// `--csv` rows include it; the exit status says a query failed.
#[test]
fn eval_goes_on_past_an_unreadable_query() {
    let dir = temp_dir("eval-missing");
    let bundle = brighton_bundle(&dir);
    let queries = dir.join("queries.csv");
    std::fs::write(
        &queries,
        "name,latitude,longitude\n\
         DJI_0033.JPG,46.84254325,-91.99370269\n\
         missing.JPG,46.8428,-91.9941\n\
         DJI_0019.JPG,46.84269067,-91.99442728\n",
    )
    .unwrap();
    let images = data_dir().join("brighton-beach/images");
    let rows = dir.join("rows.csv");
    let o = skyloc_within(
        600,
        &[
            "eval",
            "--queries",
            queries.to_str().unwrap(),
            "--images",
            images.to_str().unwrap(),
            "--bundle",
            &bundle,
            "--model",
            &model(),
            "--csv",
            rows.to_str().unwrap(),
            "--json",
        ],
        None,
    );
    let written = std::fs::read_to_string(&rows);
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    let v = json(&o);
    let q = v["queries"].as_array().unwrap();
    let names: Vec<&str> = q.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["DJI_0033.JPG", "missing.JPG", "DJI_0019.JPG"]);
    assert_eq!(q[1]["status"], "error", "{}", q[1]);
    assert!(q[1]["reason"].as_str().unwrap().contains("missing.JPG"), "{}", q[1]);
    for r in [&q[0], &q[2]] {
        assert!(["localized", "not_localized"].contains(&r["status"].as_str().unwrap()), "{r}");
    }
    assert_eq!(v["error"]["queries"], 3);
    let written = written.expect("the --csv rows are written");
    let lines: Vec<&str> = written.lines().collect();
    assert_eq!(lines.len(), 4, "{written}");
    assert!(lines[2].starts_with("missing.JPG,error,"), "{written}");
}

#[test]
fn one_bad_photo_does_not_stop_a_multi_photo_locate() {
    let dir = temp_dir("multi-locate");
    let text = dir.join("notes.jpg");
    std::fs::write(&text, "not a photo\n").unwrap();
    let missing = dir.join("missing.jpg");
    let good = data_dir().join("brighton-beach/images/DJI_0033.JPG");
    let (bundle, m) = (brighton_bundle(&dir), model());
    let o = skyloc_within(
        300,
        &[
            "locate",
            missing.to_str().unwrap(),
            good.to_str().unwrap(),
            text.to_str().unwrap(),
            "--bundle",
            &bundle,
            "--model",
            &m,
            "--json",
        ],
        None,
    );
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(o.status.code(), Some(1), "a photo failed");
    let lines: Vec<serde_json::Value> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "one object per photo: {lines:?}");
    for (v, path) in lines.iter().zip([&missing, &good, &text]) {
        assert_eq!(v["photo"], path.to_str().unwrap(), "{v}");
    }
    assert_eq!(lines[0]["status"], "error");
    assert!(lines[0]["error"].as_str().unwrap().contains("missing.jpg"), "{}", lines[0]);
    assert!(["localized", "not_localized"].contains(&lines[1]["status"].as_str().unwrap()));
    assert_eq!(lines[2]["status"], "error");
    assert_eq!(lines[2]["kind"], "bad_input");
    assert!(lines[2]["error"].as_str().unwrap().contains("not a JPEG or PNG"), "{}", lines[2]);
}

/// The fields of each line of RFC 4180 `text` (quoted fields may hold commas,
/// doubled quotes and line breaks).
fn parse_csv(text: &str) -> Vec<Vec<String>> {
    let (mut rows, mut row, mut field) = (Vec::new(), Vec::new(), String::new());
    let (mut chars, mut quoted) = (text.chars().peekable(), false);
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') if field.is_empty() => quoted = true,
            (false, ',') => row.push(std::mem::take(&mut field)),
            (false, '\n') => {
                row.push(std::mem::take(&mut field));
                rows.push(std::mem::take(&mut row));
            }
            (false, c) => field.push(c),
        }
    }
    assert!(!quoted && field.is_empty() && row.is_empty(), "the CSV ends in a line end: {text:?}");
    rows
}

const LOCATE_CSV_HEADER: &str = "photo,captured,status,latitude_deg,longitude_deg,height_m,\
    heading_deg,sigma_east_m,sigma_north_m,inliers,gnss_latitude_deg,gnss_longitude_deg,\
    error_to_gnss_m,reason";

/// `locate FOLDER --csv`: the folder's photos (any case of .jpg/.jpeg/.png, not
/// its subfolders or other files) are each located or reported, and the CSV has
/// one row per photo in order of capture time, photos without one last. Names
/// run against the capture order, so name order would fail; the truncated
/// JPEG's EXIF is whole, so its error row still has its capture time.
#[test]
fn locate_a_folder_writes_a_csv_row_per_photo_in_order_of_capture_time() {
    use std::os::unix::fs::symlink;
    let dir = temp_dir("locate-folder");
    let photos = dir.join("photos");
    std::fs::create_dir_all(photos.join("sub")).unwrap();
    let images = data_dir().join("brighton-beach/images");
    // DJI_0033 was taken at 16:33:49, DJI_0019 at 16:32:06, DJI_0021 at 16:32:20.
    symlink(images.join("DJI_0033.JPG"), photos.join("a_0033.jpg")).unwrap();
    symlink(images.join("DJI_0019.JPG"), photos.join("b_0019.JPG")).unwrap();
    let whole = std::fs::read(images.join("DJI_0021.JPG")).unwrap();
    std::fs::write(photos.join("c_0021_cut.Jpeg"), &whole[..whole.len() / 2]).unwrap();
    // No EXIF, so no capture time: last, though first by name.
    let png = image::RgbImage::from_fn(320, 240, |x, y| {
        image::Rgb([(x * 7 % 251) as u8, (y * 13 % 241) as u8, ((x * y) % 239) as u8])
    });
    png.save(photos.join("0_plain.png")).unwrap();
    std::fs::write(photos.join("notes.txt"), "not a photo\n").unwrap();
    symlink(images.join("DJI_0022.JPG"), photos.join("sub/d_0022.jpg")).unwrap();
    let (bundle, m) = (brighton_bundle(&dir), model());
    let out = dir.join("out.csv");
    let o = skyloc_within(
        600,
        &[
            "locate",
            photos.to_str().unwrap(),
            "--bundle",
            &bundle,
            "--model",
            &m,
            "--csv",
            out.to_str().unwrap(),
            "--json",
        ],
        None,
    );
    let text = std::fs::read_to_string(&out);
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(o.status.code(), Some(1), "a photo failed: {}", String::from_utf8_lossy(&o.stderr));
    // Standard output: one object per photo, in name order.
    let lines: Vec<serde_json::Value> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let shown: Vec<String> = lines
        .iter()
        .map(|v| {
            let p = std::path::PathBuf::from(v["photo"].as_str().unwrap());
            p.file_name().unwrap().to_str().unwrap().to_owned()
        })
        .collect();
    assert_eq!(shown, ["0_plain.png", "a_0033.jpg", "b_0019.JPG", "c_0021_cut.Jpeg"]);
    assert_eq!(lines[1]["captured"], "2016-06-23T16:33:49", "{}", lines[1]);
    assert_eq!(lines[3]["status"], "error", "{}", lines[3]);

    let text = text.expect("the CSV is written");
    assert!(!text.contains('\r'), "\\n line ends");
    let rows = parse_csv(&text);
    assert_eq!(rows[0].join(","), LOCATE_CSV_HEADER);
    assert_eq!(rows.len(), 5, "a header and one row per photo: {text}");
    for r in &rows {
        assert_eq!(r.len(), 14, "{r:?}");
    }
    let col = |r: &[String], name: &str| {
        r[LOCATE_CSV_HEADER.split(',').position(|c| c == name).unwrap()].clone()
    };
    let order: Vec<(String, String)> =
        rows[1..].iter().map(|r| (col(r, "photo"), col(r, "captured"))).collect();
    assert_eq!(
        order,
        [
            ("b_0019.JPG".into(), "2016-06-23T16:32:06".into()),
            ("c_0021_cut.Jpeg".into(), "2016-06-23T16:32:20".into()),
            ("a_0033.jpg".into(), "2016-06-23T16:33:49".into()),
            ("0_plain.png".into(), String::new()),
        ],
        "{text}"
    );
    let (early, cut, late, plain) = (&rows[1], &rows[2], &rows[3], &rows[4]);
    // The truncated JPEG: an error row with its reason and no result.
    assert_eq!(col(cut, "status"), "error");
    assert!(col(cut, "reason").contains("c_0021_cut.Jpeg"), "{cut:?}");
    for empty in ["latitude_deg", "height_m", "inliers", "gnss_latitude_deg", "error_to_gnss_m"] {
        assert_eq!(col(cut, empty), "", "{empty}: {cut:?}");
    }
    // The Brighton photos are located: their own GNSS is given, a fix has 8 decimals
    // and its distance from that GNSS.
    for (r, gnss_lat) in [(early, "46.84269067"), (late, "46.84254325")] {
        let status = col(r, "status");
        assert!(["localized", "not_localized"].contains(&status.as_str()), "{r:?}");
        assert_eq!(col(r, "gnss_latitude_deg"), gnss_lat, "{r:?}");
        assert!(col(r, "inliers").parse::<usize>().is_ok(), "{r:?}");
        if status == "localized" {
            let lat = col(r, "latitude_deg");
            assert_eq!(lat.split('.').nth(1).map(str::len), Some(8), "{r:?}");
            assert!(col(r, "error_to_gnss_m").parse::<f64>().unwrap() >= 0.0, "{r:?}");
            assert!(col(r, "sigma_east_m").parse::<f64>().unwrap() > 0.0, "{r:?}");
            assert_eq!(col(r, "reason"), "", "{r:?}");
        } else {
            assert_eq!(col(r, "latitude_deg"), "", "{r:?}");
            assert_ne!(col(r, "reason"), "", "{r:?}");
        }
    }
    // The PNG has no GNSS and no capture time.
    assert_ne!(col(plain, "status"), "localized", "{plain:?}");
    assert_eq!(col(plain, "gnss_latitude_deg"), "", "{plain:?}");
}

/// A folder without photos is a clear error, and `--csv` onto a photo of
/// the folder is refused: both before the bundle is opened.
#[test]
fn locate_refuses_an_empty_folder_and_a_csv_onto_a_photo() {
    let dir = temp_dir("locate-folder-refused");
    let (refs, png) = small_region(&dir);
    let empty = dir.join("empty");
    std::fs::create_dir_all(empty.join("sub")).unwrap();
    std::fs::write(empty.join("notes.txt"), "not a photo\n").unwrap();
    std::fs::write(empty.join("sub/photo.jpg"), "in a subfolder\n").unwrap();
    let absent = dir.join("absent.skyb");
    let m = model();
    let locate = |extra: &[&str]| {
        let mut args = vec!["locate"];
        args.extend_from_slice(extra);
        args.extend(["--bundle", absent.to_str().unwrap(), "--model", &m, "--json"]);
        skyloc_within(60, &args, None)
    };
    let (code, kind, error) = error_of(&locate(&[empty.to_str().unwrap()]));
    assert_eq!((code, kind.as_str()), (Some(1), "bad_input"), "{error}");
    assert!(error.contains("empty") && error.contains("no photo"), "{error}");

    let original = std::fs::read(&png).unwrap();
    let o = locate(&[refs.to_str().unwrap(), "--csv", png.to_str().unwrap()]);
    let (code, _, error) = error_of(&o);
    assert_eq!(code, Some(1), "{error}");
    assert!(error.contains("--csv") && error.contains("would replace"), "{error}");
    assert_eq!(std::fs::read(&png).unwrap(), original, "the photo is untouched");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn tile_sides_outside_the_accepted_range_and_zero_keypoints_are_refused() {
    let dir = temp_dir("side-range");
    let (refs, _) = small_region(&dir);
    let out = dir.join("b.skyb");
    let m = model();
    let run = |extra: &[&str]| {
        let mut args = vec!["bundle", refs.to_str().unwrap(), "--model", &m];
        args.extend_from_slice(&["--out", out.to_str().unwrap(), "--json"]);
        args.extend_from_slice(extra);
        skyloc_within(60, &args, None)
    };
    for side in ["0.001", "0.5", "20000"] {
        let (code, _, error) = error_of(&run(&["--tile-side-m", side]));
        assert_eq!(code, Some(1), "{error}");
        assert!(error.contains("--tile-side-m") && error.contains(side), "{side}: {error}");
        assert!(error.contains("outside 1 ..= 10000 m"), "{error}");
    }
    // `--max-keypoints 0` would keep every keypoint: a usage error.
    let o = run(&["--max-keypoints", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// A version-1 bundle of `n` synthetic tiles (no model needed: `--upgrade` only rewrites).
fn v1_bundle(n: usize) -> (Vec<u8>, skyloc::region::bundle::ModelIdentity) {
    use skyloc::geo::georef::{Crs, GeoTransform, TileGeoref};
    use skyloc::geo::projection::UtmZone;
    use skyloc::region::bundle::{ModelIdentity, TileInput, TilingInfo};
    let model = ModelIdentity {
        sha256: "0".repeat(64),
        name: "synthetic".into(),
        input_size: (224, 224),
        descriptor_dim: 4,
        global_dim: 3,
    };
    let records: Vec<TileInput> = (0..n)
        .map(|i| {
            let x0 = 500_000.0 + 50.0 * i as f64;
            let t = GeoTransform::new(
                Crs::Utm(UtmZone::new(15, true).unwrap()),
                x0,
                5_188_000.0,
                0.5,
                0.5,
            )
            .unwrap();
            let kp = 3 + i;
            TileInput {
                region: "synthetic".into(),
                georef: TileGeoref::new(format!("tile{i}"), 200, 200, t).unwrap(),
                network_gsd_m: 100.0 / 224.0,
                global: vec![0.6, 0.8, 0.0],
                keypoints: (0..kp).map(|k| [k as f64 + 0.25, 2.0 * k as f64]).collect(),
                scores: vec![1.0; kp],
                descriptors: (0..kp)
                    .flat_map(
                        |k| if k % 2 == 0 { [1.0, 0.0, 0.0, 0.0] } else { [0.0, 0.6, 0.8, 0.0] },
                    )
                    .collect(),
                image: vec![0xFF, 0xD8, 0xFF, 0xD9],
                image_mime: "image/jpeg".into(),
            }
        })
        .collect();
    (
        skyloc::region::bundle::v1::write(&model, &TilingInfo::new(100.0, 0.5, 1024), &records)
            .unwrap(),
        model,
    )
}

#[test]
fn a_version_1_bundle_is_upgraded_with_its_features_unchanged() {
    use skyloc::region::bundle::{Bundle, BundleLimits};
    let dir = temp_dir("upgrade");
    let (old_bytes, _) = v1_bundle(3);
    let old = dir.join("old.skyb");
    std::fs::write(&old, &old_bytes).unwrap();
    let new = dir.join("new.skyb");
    let o = skyloc(
        &["bundle", "--upgrade", old.to_str().unwrap(), "--out", new.to_str().unwrap(), "--json"],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let v = json(&o);
    assert_eq!((v["tiles"].as_u64(), v["version"].as_u64()), (Some(3), Some(2)), "{v}");
    let (a, b) = (
        Bundle::from_bytes(&old_bytes, &BundleLimits::default()).unwrap(),
        Bundle::open_path(&new, &BundleLimits::default()).unwrap(),
    );
    assert_eq!((a.version(), b.version()), (1, 2));
    for id in 0..3 {
        let (fa, fb) = (a.features(id).unwrap(), b.features(id).unwrap());
        assert_eq!(fa.keypoints, fb.keypoints);
        assert_eq!(fa.descriptors, fb.descriptors);
        assert_eq!(a.georef(id).unwrap(), b.georef(id).unwrap());
        assert_eq!(a.image(id).unwrap(), b.image(id).unwrap());
    }
    // Never onto its input; a file that is not a bundle is a bad-input error.
    let o = skyloc(
        &["bundle", "--upgrade", old.to_str().unwrap(), "--out", old.to_str().unwrap()],
        None,
    );
    assert_ne!(o.status.code(), Some(0));
    assert_eq!(std::fs::read(&old).unwrap(), old_bytes, "the input was touched");
    let junk = dir.join("junk.skyb");
    std::fs::write(&junk, b"not a bundle").unwrap();
    let o = skyloc(
        &["bundle", "--upgrade", junk.to_str().unwrap(), "--out", new.to_str().unwrap()],
        None,
    );
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&dir).ok();
}

//! `geo` and `georef` against the real data in `shared/data` (read by path,
//! never copied). Fails loudly when the data folder is missing.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;
use data::data_dir;

use skyloc::geo::georef::{self, Crs, RegionOptions, TileGeoref};
use skyloc::geo::projection::{self, LatLon, LocalFrame};
use skyloc::ErrorKind;
use std::path::Path;

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()))
}

fn text(p: &Path) -> String {
    String::from_utf8(read(p)).unwrap_or_else(|e| panic!("{} is not UTF-8: {e}", p.display()))
}

/// Rows of a simple CSV (no quoted commas) as header-keyed maps.
fn csv_rows(p: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let t = text(p);
    let mut lines = t.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> =
        lines.next().expect("header").split(',').map(|h| h.trim().to_owned()).collect();
    lines
        .map(|l| header.iter().cloned().zip(l.split(',').map(|v| v.trim().to_owned())).collect())
        .collect()
}

fn f(row: &std::collections::HashMap<String, String>, k: &str) -> f64 {
    row[k].parse().unwrap_or_else(|_| panic!("{k} = {:?} is not a number", row[k]))
}

fn image_size(p: &Path) -> Option<(u32, u32)> {
    image::ImageReader::open(p).ok()?.with_guessed_format().ok()?.into_dimensions().ok()
}

fn brighton_tile(d: &Path) -> TileGeoref {
    let g =
        georef::parse_geotiff(&read(&d.join("brighton-beach/reference/orthophoto.tif"))).unwrap();
    g.into_tile("orthophoto.tif").unwrap()
}

#[test]
fn brighton_geotiff_equals_sidecar_json() {
    let d = data_dir();
    let g =
        georef::parse_geotiff(&read(&d.join("brighton-beach/reference/orthophoto.tif"))).unwrap();
    assert_eq!((g.width, g.height), (212, 212));
    assert_eq!(g.raster_type, georef::RasterType::PixelIsArea);
    assert_eq!(g.nodata, None, "its no-data is the alpha band, not a GDAL_NODATA tag");
    let json_path = d.join("brighton-beach/reference/orthophoto_georef.json");
    let s = georef::parse_sidecar(&text(&json_path)).unwrap();
    assert_eq!(s.transform, g.transform, "GeoTIFF and JSON georefs differ");
    assert_eq!(s.size, Some((212, 212)));
    assert_eq!(s.transform, georef::parse_sidecar_json(&text(&json_path)).unwrap());
    assert_eq!(g.transform.crs, Crs::Utm(projection::UtmZone { number: 15, north: true }));
    // The JSON's corner lon/lat (outer corners) against ours.
    let v: serde_json::Value = serde_json::from_str(&text(&json_path)).unwrap();
    let tile = g.into_tile("orthophoto.tif").unwrap();
    let ours = tile.corners_latlon().unwrap();
    let mut worst = 0.0f64;
    for (k, c) in ["top_left", "top_right", "bottom_right", "bottom_left"].iter().zip(ours) {
        let lon = v["corners_lon_lat_wgs84"][k][0].as_f64().unwrap();
        let lat = v["corners_lon_lat_wgs84"][k][1].as_f64().unwrap();
        worst = worst.max((lon - c.lon_deg).abs()).max((lat - c.lat_deg).abs());
    }
    println!("brighton corner lon/lat max difference: {worst:.2e} deg");
    assert!(worst < 1e-9, "{worst}");
    let gsd = tile.ground_sample_distance_m().unwrap();
    assert!((gsd - 0.50023).abs() < 1e-4, "{gsd}");
}

#[test]
fn brighton_ground_truth_utm_pixels_and_bounds() {
    let d = data_dir();
    let tile = brighton_tile(&d);
    let rows = csv_rows(&d.join("brighton-beach/ground_truth.csv"));
    assert_eq!(rows.len(), 12);
    let (mut worst_m, mut worst_px) = (0.0f64, 0.0f64);
    for r in &rows {
        let p = LatLon::new(f(r, "latitude"), f(r, "longitude")).unwrap();
        let u = projection::to_utm(p).unwrap();
        assert_eq!(u.zone.epsg(), 32615, "{}", r["filename"]);
        let de = (u.easting_m - f(r, "utm15n_easting")).abs();
        let dn = (u.northing_m - f(r, "utm15n_northing")).abs();
        worst_m = worst_m.max(de).max(dn);
        assert!(de <= 1e-3 && dn <= 1e-3, "{}: dE {de} dN {dn}", r["filename"]);
        let px = tile.transform.latlon_to_pixel(p).unwrap();
        let (dx, dy) = (
            (px[0] - (f(r, "ortho_px_x") - 0.5)).abs(),
            (px[1] - (f(r, "ortho_px_y") - 0.5)).abs(),
        );
        worst_px = worst_px.max(dx).max(dy);
        assert!(dx <= 0.01 && dy <= 0.01, "{}: px {px:?}", r["filename"]);
        let inside = r["inside_ortho_bounds"] == "True";
        assert_eq!(tile.contains_latlon(p), inside, "{}", r["filename"]);
        // UTM → lat/lon → UTM through a local frame on the tile centre
        let frame = LocalFrame::from_latlon(tile.centre_latlon().unwrap()).unwrap();
        let en = tile.transform.pixel_to_local(&frame, px).unwrap();
        let q = frame.local_to_latlon(en).unwrap();
        assert!((q.lat_deg - p.lat_deg).abs() < 1e-10 && (q.lon_deg - p.lon_deg).abs() < 1e-10);
    }
    assert!(
        !tile.contains_latlon(LatLon::new(46.84260708, -91.99455989).unwrap()),
        "DJI_0018 is outside"
    );
    println!("brighton GT: max |UTM - pyproj| {worst_m:.2e} m (CSV rounded to mm), max pixel diff {worst_px:.2e} px");
}

fn wildnav_sizes(map: &Path) -> impl Fn(&str) -> Option<(u32, u32)> + '_ {
    move |name: &str| image_size(&map.join(name))
}

#[test]
fn wildnav_map_csv_variants_agree_and_tiles_share_edges() {
    let d = data_dir();
    let map = d.join("wildnav-turku/map");
    let full =
        georef::parse_map_csv_index(&text(&map.join("map.csv")), wildnav_sizes(&map)).unwrap();
    assert_eq!(full.missing, vec!["sat_map_07.png", "sat_map_09.png", "sat_map_10.png"]);
    let avail = georef::parse_map_csv(&text(&map.join("map_available.csv")), |_| None).unwrap();
    assert_eq!(full.tiles.len(), 12);
    assert_eq!(full.tiles, avail, "map.csv and map_available.csv disagree");
    // adjacency by geometry: neighbours share an edge within 0.5 m
    let frame = LocalFrame::from_latlon(avail[0].centre_latlon().unwrap()).unwrap();
    let local = |p: LatLon| frame.latlon_to_local(p).unwrap();
    let dist = |a: LatLon, b: LatLon| {
        let (a, b) = (local(a), local(b));
        (a[0] - b[0]).hypot(a[1] - b[1])
    };
    let (mut pairs, mut worst) = (0, 0.0f64);
    for a in &avail {
        let ca = a.corners_latlon().unwrap();
        for b in &avail {
            let cb = b.corners_latlon().unwrap();
            // b east of a: a's TR/BR against b's TL/BL; b south of a: a's BL/BR against b's TL/TR
            for (p, q) in [((ca[1], ca[2]), (cb[0], cb[3])), ((ca[3], ca[2]), (cb[0], cb[1]))] {
                let (d0, d1) = (dist(p.0, q.0), dist(p.1, q.1));
                if d0 < 20.0 && d1 < 20.0 {
                    pairs += 1;
                    worst = worst.max(d0).max(d1);
                }
            }
        }
    }
    println!("wildnav: {pairs} adjacent pairs, max corner gap {worst:.3} m");
    assert_eq!(pairs, 13);
    assert!(worst <= 0.5, "{worst}");
    for t in &avail {
        let gsd = t.ground_sample_distance_m().unwrap();
        assert!((0.13..0.145).contains(&gsd), "{}: {gsd}", t.name);
        let fp = t.footprint_m().unwrap();
        assert!((fp[0] - 198.9).abs() < 1.5 && (fp[1] - 172.6).abs() < 1.5, "{}: {fp:?}", t.name);
    }
    // README GT table: drone_image_1 in sat_map_00 at their (687.1, 590.9).
    let rows = csv_rows(&d.join("wildnav-turku/query_metadata/photo_metadata.csv"));
    let p = LatLon::new(f(&rows[0], "Latitude"), f(&rows[0], "Longitude")).unwrap();
    let t00 = avail.iter().find(|t| t.name == "sat_map_00.png").unwrap();
    let px = t00.transform.latlon_to_pixel(p).unwrap();
    assert!((px[0] - 686.6).abs() < 0.1 && (px[1] - 590.4).abs() < 0.1, "{px:?}");
    let extra = csv_rows(
        &d.join("wildnav-turku/query_metadata/photo_metadata_extra_qxiong1991_IME-main.csv"),
    );
    for (i, r) in rows.iter().chain(&extra).enumerate() {
        let p = LatLon::new(f(r, "Latitude"), f(r, "Longitude")).unwrap();
        let inside: Vec<&str> =
            avail.iter().filter(|t| t.contains_latlon(p)).map(|t| t.name.as_str()).collect();
        let expected = if i == 0 { "sat_map_00.png" } else { "sat_map_03.png" };
        assert_eq!(inside, vec![expected], "{}", r["Filename"]);
    }
}

#[test]
fn aero_vloc_metadata_and_query_inside() {
    let d = data_dir();
    let map = d.join("aero-vloc-sample/map");
    let idx = georef::parse_map_metadata_txt(&text(&map.join("map_metadata.txt")), |n| {
        image_size(&map.join(n))
    })
    .unwrap();
    assert!(idx.missing.is_empty());
    assert_eq!(idx.tiles.len(), 2);
    for t in &idx.tiles {
        assert_eq!((t.width, t.height), (1280, 1230));
        let gsd = t.ground_sample_distance_m().unwrap();
        assert!((gsd - 0.338).abs() < 0.01, "{gsd}");
    }
    let q = csv_rows(&d.join("aero-vloc-sample/queries/queries.csv"));
    assert_eq!(q.len(), 1);
    let p = LatLon::new(f(&q[0], "latitude"), f(&q[0], "longitude")).unwrap();
    assert!(idx.tiles[0].contains_latlon(p) && !idx.tiles[1].contains_latlon(p));
    let px = idx.tiles[0].transform.latlon_to_pixel(p).unwrap();
    assert!((px[0] - 420.5).abs() < 0.1 && (px[1] - 582.4).abs() < 0.1, "{px:?}");
}

fn ortholoc_camera_centre(d: &Path) -> [f64; 3] {
    let v: serde_json::Value =
        serde_json::from_str(&text(&d.join("ortholoc-demo/gt/urban_residential_extrinsics.json")))
            .unwrap();
    let m = |i: usize, j: usize| v["pose_w2c"][i][j].as_f64().unwrap();
    let c = |j: usize| -(0..3).map(|i| m(i, j) * m(i, 3)).sum::<f64>();
    [c(0), c(1), c(2)]
}

#[test]
fn ortholoc_local_metric_geotiffs() {
    let d = data_dir();
    let dop = read(&d.join("ortholoc-demo/reference/urban_residential_DOP.tif"));
    let e = georef::parse_geotiff(&dop).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::BadInput);
    assert!(e.to_string().contains("LOCAL"), "{e}");
    let c = ortholoc_camera_centre(&d);
    assert!((c[0] + 61.81).abs() < 0.01 && (c[1] + 16.03).abs() < 0.01, "{c:?}");
    for (file, x0, y0) in [
        ("urban_residential_DOP.tif", -92.821045, 92.836182),
        ("urban_residential_xDOP.tif", -92.827738, 92.827822),
    ] {
        let g = georef::parse_geotiff_with(
            &read(&d.join("ortholoc-demo/reference").join(file)),
            Some(Crs::LocalMetric),
        )
        .unwrap();
        assert_eq!((g.width, g.height), (1024, 1024));
        // tifffile reads GDAL_NODATA '0' and JPEG compression in both files.
        assert_eq!(g.nodata, Some(georef::NoDataValue { value: 0.0, lossy: true }), "{file}");
        // The DOPs have no region without data; their value is ignored (black shadow pixels
        // are ground), and they have no alpha channel.
        let (_, mask) = skyloc::region::reference::decode_reference_image(
            &read(&d.join("ortholoc-demo/reference").join(file)),
            file,
        )
        .unwrap();
        assert!(mask.is_none(), "{file}");
        let t = g.transform;
        assert_eq!(t.crs, Crs::LocalMetric);
        assert!((t.origin_x - x0).abs() < 1e-6 && (t.origin_y - y0).abs() < 1e-6, "{t:?}");
        assert!(
            (t.pixel_width - 0.181519).abs() < 1e-6 && (t.pixel_height - 0.181519).abs() < 1e-6
        );
        let tile = g.into_tile(file).unwrap();
        assert!(tile.contains_crs([c[0], c[1]]), "{file}: camera centre outside");
        let fp = tile.footprint_m().unwrap();
        assert!((fp[0] - 185.9).abs() < 0.1 && (fp[1] - 185.9).abs() < 0.1);
        if file.ends_with("_DOP.tif") {
            // README: DOP pixel (170.9, 599.7) in the corner convention
            let px = tile.transform.crs_to_pixel([c[0], c[1]]);
            assert!((px[0] - 170.4).abs() < 0.1 && (px[1] - 599.2).abs() < 0.1, "{px:?}");
        }
    }
}

#[test]
fn load_region_folder_on_every_reference_dir() {
    let d = data_dir();
    let b = georef::load_region_folder_with(
        &d.join("brighton-beach/reference"),
        &RegionOptions::default(),
    )
    .unwrap();
    assert_eq!(b.tiles.len(), 1, "{:?}", b.tiles);
    assert!(b.tiles[0].0.ends_with("orthophoto.png"));
    assert_eq!(b.tiles[0].1.transform, brighton_tile(&d).transform);
    assert!(b.skipped.iter().any(|(p, _)| p.ends_with("orthophoto.tif")));

    let w =
        georef::load_region_folder_with(&d.join("wildnav-turku/map"), &RegionOptions::default())
            .unwrap();
    assert_eq!(w.tiles.len(), 12);
    assert!(w.skipped.is_empty(), "{:?}", w.skipped);

    let a = georef::load_region_folder(&d.join("aero-vloc-sample/map")).unwrap();
    assert_eq!(a.len(), 2);
    assert_eq!((a[0].1.name.as_str(), a[1].1.name.as_str()), ("0.png", "1.png"));

    let o = d.join("ortholoc-demo/reference");
    let e = georef::load_region_folder(&o).unwrap_err();
    assert!(
        e.to_string().contains("urban_residential_DOP.tif") && e.to_string().contains("LOCAL"),
        "{e}"
    );
    let opts = RegionOptions { crs_override: Some(Crs::LocalMetric) };
    let o = georef::load_region_folder_with(&o, &opts).unwrap();
    assert_eq!(o.tiles.len(), 2);
    let c = ortholoc_camera_centre(&d);
    assert!(o.tiles.iter().all(|(_, t)| t.contains_crs([c[0], c[1]])));

    let missing = georef::load_region_folder(&d.join("no-such-folder")).unwrap_err();
    assert_eq!(missing.kind(), ErrorKind::BadInput);
    let nothing = georef::load_region_folder(&d.join("aero-vloc-sample/queries")).unwrap_err();
    assert!(nothing.to_string().contains("no georeferenced image"), "{nothing}");
}

#[test]
fn a_geotiff_with_a_gdal_external_mask_is_refused_with_how_to_fix_it() {
    let d = data_dir();
    let dir = std::env::temp_dir().join(format!("skyloc-msk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tif = dir.join("orthophoto.tif");
    std::fs::copy(d.join("brighton-beach/reference/orthophoto.tif"), &tif).unwrap();
    assert_eq!(georef::load_region_folder(&dir).unwrap().len(), 1);
    std::fs::write(dir.join("orthophoto.tif.msk"), b"").unwrap();
    let e = georef::load_region_folder(&dir).unwrap_err();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
    assert!(e.to_string().contains("orthophoto.tif") && e.to_string().contains("alpha"), "{e}");
}

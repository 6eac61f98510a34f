//! One fuzz target per family of parsers of untrusted bytes, shared by the
//! cargo-fuzz binaries (`fuzz/fuzz_targets/*.rs`, nightly, libFuzzer) and the
//! short mutation pass of the test suite (`tests/fuzz_short.rs`, stable).
//!
//! A target returns normally for every input, `Ok` or `Err` alike; it panics
//! only on a genuine bug: a panic inside a parser, a limit broken, or an `Ok`
//! result that contradicts itself or another parser's reading of the same
//! bytes. Limits are smaller than the library's defaults so that no single
//! input is slow.
#![allow(dead_code)]

use skyloc::geo::georef::{
    geotiff_nodata, parse_geotiff_with, parse_map_csv, parse_map_csv_index, parse_map_metadata_txt,
    parse_prj, parse_sidecar, parse_sidecar_json, parse_world_file, Crs, TileGeoref, TileIndex,
};
use skyloc::imagery::photo::{
    decode_photo, parse_dji_xmp, read_metadata, sniff_format, DjiXmp, Limits, PhotoMetadata,
    MAX_ABS_ALTITUDE_M, MAX_ABS_ANGLE_DEG, MAX_EXIF_TEXT_BYTES, MAX_FOCAL_LENGTH_MM,
};
use skyloc::region::bundle::{seal, Bundle, BundleLimits};
use skyloc::region::reference::decode_reference_image;

/// A target: runs one input, panics only on a bug.
pub type Target = fn(&[u8]);

/// Every target, by the name of its cargo-fuzz binary and corpus folder.
pub const TARGETS: [(&str, Target); 7] = [
    ("photo", photo),
    ("bundle", bundle),
    ("geotiff", geotiff),
    ("world_file", world_file),
    ("sidecar_json", sidecar_json),
    ("map_index", map_index),
    ("reference_image", reference_image),
];

/// Photo limits of the targets: 1 MP, so a crafted header cannot make one run slow.
pub const PHOTO_LIMITS: Limits = Limits {
    max_bytes: 1 << 20,
    max_pixels: 1 << 20,
    max_dimension: 4096,
    max_alloc_bytes: 32 << 20,
};

/// Largest image (pixels, from its header) handed to [`decode_reference_image`],
/// which has no pixel limit of its own beyond the `image` crate's allocation
/// limit: reference orthophotos are large by nature.
pub const REFERENCE_MAX_PIXELS: u64 = 1 << 20;

/// Photo decode and metadata: JPEG/PNG container scan, EXIF (GPS, focal,
/// orientation, text), XMP (DJI flight record), pixel decode and orientation.
pub fn photo(data: &[u8]) {
    let limits = PHOTO_LIMITS;
    let sniffed = sniff_format(data);
    let metadata = read_metadata(data, &limits);
    let decoded = decode_photo(data, &limits);
    if let Ok(m) = &metadata {
        assert_eq!(
            sniffed.as_ref().ok(),
            Some(&m.format),
            "read_metadata Ok on an unsniffable format"
        );
        check_metadata(m, &limits);
    }
    if let Ok(p) = &decoded {
        let m = metadata.as_ref().expect("decode_photo Ok where read_metadata fails");
        assert_eq!(&p.metadata, m, "decode_photo's metadata differs from read_metadata's");
        assert_eq!((m.width, m.height), p.image.dimensions(), "decoded size is not the metadata's");
    }
    if let Some(d) = parse_dji_xmp(data) {
        check_dji(&d);
    }
}

fn check_metadata(m: &PhotoMetadata, limits: &Limits) {
    assert!(m.width > 0 && m.height > 0, "empty photo {}x{} accepted", m.width, m.height);
    assert!(m.width <= limits.max_dimension && m.height <= limits.max_dimension, "dimension limit");
    assert!(u64::from(m.width) * u64::from(m.height) <= limits.max_pixels, "pixel limit");
    assert!((1..=8).contains(&m.orientation), "orientation {}", m.orientation);
    if let Some(g) = m.gps {
        assert!((-90.0..=90.0).contains(&g.lat_deg), "GPS latitude {}", g.lat_deg);
        assert!((-180.0..=180.0).contains(&g.lon_deg), "GPS longitude {}", g.lon_deg);
        if let Some(a) = g.altitude_m {
            assert!(a.is_finite() && a.abs() <= MAX_ABS_ALTITUDE_M, "GPS altitude {a}");
        }
    }
    for f in [m.focal_length_mm, m.focal_35mm_mm].into_iter().flatten() {
        assert!(f > 0.0 && f <= MAX_FOCAL_LENGTH_MM, "focal length {f}");
    }
    for t in [&m.make, &m.model, &m.datetime_original].into_iter().flatten() {
        // At most MAX_EXIF_TEXT_BYTES raw bytes are kept, each one char at most.
        assert!(!t.is_empty() && t.chars().count() <= MAX_EXIF_TEXT_BYTES, "EXIF text {t:?}");
    }
    if let Some(d) = &m.dji {
        check_dji(d);
    }
}

fn check_dji(d: &DjiXmp) {
    for a in [d.relative_altitude_m, d.absolute_altitude_m].into_iter().flatten() {
        assert!(a.is_finite() && a.abs() <= MAX_ABS_ALTITUDE_M, "DJI altitude {a}");
    }
    let angles = [
        d.gimbal_yaw_deg,
        d.gimbal_pitch_deg,
        d.gimbal_roll_deg,
        d.flight_yaw_deg,
        d.flight_pitch_deg,
        d.flight_roll_deg,
    ];
    for a in angles.into_iter().flatten() {
        assert!(a.is_finite() && a.abs() <= MAX_ABS_ANGLE_DEG, "DJI angle {a}");
    }
    if let Some(v) = d.dewarp_data {
        assert!(v.iter().all(|x| x.is_finite()) && v[0] > 0.0 && v[1] > 0.0, "DewarpData {v:?}");
    }
    if let Some(f) = d.dewarp_flag {
        assert!(f == 0.0 || f == 1.0, "DewarpFlag {f}");
    }
    assert_ne!(*d, DjiXmp::default(), "Some(DjiXmp) with no value");
}

/// Region bundle reader, both versions. The input is opened as it is (a
/// version-2 file, or any bytes), and sealed with its own SHA-256 as a
/// version-1 body so that mutations reach the version-1 structure checks
/// instead of stopping at the checksum; that body is read once more with its
/// header length set to that of the JSON value that starts at byte 16 (so
/// that edits of the header JSON keep it framed). Every tile of a bundle that
/// opens is read: its features (checked against its entry) and its image.
pub fn bundle(data: &[u8]) {
    bundle_bytes(data);
    bundle_bytes(&seal(data));
    if let Some(json) = data.get(16..) {
        let mut values =
            serde_json::Deserializer::from_slice(json).into_iter::<serde::de::IgnoredAny>();
        if let (Some(Ok(_)), Ok(len)) = (values.next(), u32::try_from(values.byte_offset())) {
            let mut framed = data.to_vec();
            framed[12..16].copy_from_slice(&len.to_le_bytes());
            if framed != data {
                bundle_bytes(&seal(&framed));
            }
        }
    }
}

fn bundle_bytes(bytes: &[u8]) {
    let limits = BundleLimits {
        max_bytes: 8 << 20,
        max_header_bytes: 1 << 20,
        max_index_bytes: 8 << 20,
        max_tiles: 1024,
        max_keypoints_per_tile: 4096,
        max_descriptor_dim: 1024,
        cache_bytes: 1 << 20,
    };
    let Ok(b) = Bundle::from_bytes(bytes, &limits) else { return };
    let (d, g) = (b.model().descriptor_dim, b.model().global_dim);
    assert!(b.len() as u64 <= limits.max_tiles, "tile limit");
    assert!(d as u64 <= limits.max_descriptor_dim && g as u64 <= limits.max_descriptor_dim);
    assert_eq!(b.georefs().len(), b.len());
    for id in 0..b.len() {
        let e = b.entry(id).expect("entry of a listed tile");
        e.georef.validate().expect("an accepted tile's georeference validates");
        assert_eq!(b.global(id).map(<[f32]>::len), Some(g), "tile {id} global descriptor");
        if let Ok(f) = b.features(id) {
            let n = f.keypoints.len();
            assert_eq!(n, e.keypoints, "tile {id} keypoint count");
            assert!(n as u64 <= limits.max_keypoints_per_tile, "keypoint limit");
            assert_eq!(f.scores.len(), n, "tile {id} scores");
            assert_eq!(f.descriptors.len(), n * d, "tile {id} descriptors");
        }
        let _ = b.image(id);
    }
    assert!(b.image(b.len()).is_err() && b.features(b.len()).is_err(), "past the last tile");
}

/// GeoTIFF tags: GeoKeys, ModelPixelScale/Tiepoint/Transformation, GDAL_NODATA,
/// mask images. Tags only; no pixels are decoded.
pub fn geotiff(data: &[u8]) {
    let nodata = geotiff_nodata(data);
    let _ = skyloc::geo::georef::tiff_has_mask_image(data);
    for crs in [None, Some(Crs::LocalMetric), Some(Crs::Wgs84)] {
        if let Ok(g) = parse_geotiff_with(data, crs) {
            if let Some(c) = crs {
                assert_eq!(g.transform.crs, c, "CRS override ignored");
            }
            TileGeoref::new("fuzz", g.width, g.height, g.transform)
                .expect("an accepted GeoTIFF's georeference validates");
            let n = nodata.as_ref().expect("parse_geotiff Ok where geotiff_nodata fails");
            assert_eq!(
                format!("{:?}", g.nodata),
                format!("{n:?}"),
                "GDAL_NODATA read twice differs"
            );
        }
    }
}

/// World file (`.pgw/.jgw/.tfw/.wld`) and `.prj` text: the input is
/// `world file text NUL .prj text` (no NUL: the whole input is both).
pub fn world_file(data: &[u8]) {
    let (wld, prj) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, data),
    };
    let (wld, prj) = (String::from_utf8_lossy(wld), String::from_utf8_lossy(prj));
    let mut crss = vec![Crs::LocalMetric, Crs::Wgs84, Crs::WebMercator];
    if let Ok(c) = parse_prj(&prj) {
        check_crs(c);
        crss.push(c);
    }
    for line in prj.lines().take(8) {
        if let Ok(c) = Crs::parse(line) {
            check_crs(c);
        }
    }
    for crs in crss {
        if let Ok(t) = parse_world_file(&wld, crs) {
            assert_eq!(t.crs, crs);
            t.validate().expect("an accepted world file validates");
        }
    }
}

fn check_crs(c: Crs) {
    let text = match c.epsg() {
        Some(code) => format!("EPSG:{code}"),
        None => "LOCAL".to_owned(),
    };
    assert_eq!(Crs::parse(&text).ok(), Some(c), "CRS {c:?} does not parse back from {text}");
}

/// Sidecar JSON (skyloc's schema and Brighton's `orthophoto_georef.json`).
pub fn sidecar_json(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let s = parse_sidecar(&text);
    assert_eq!(
        s.as_ref().ok().map(|s| s.transform),
        parse_sidecar_json(&text).ok(),
        "parse_sidecar_json disagrees with parse_sidecar"
    );
    if let Ok(s) = s {
        s.transform.validate().expect("an accepted sidecar validates");
        if let Some((w, h)) = s.size {
            assert!(w > 0 && h > 0, "sidecar size {w}x{h}");
        }
    }
}

/// Tile indexes: wildnav `map.csv` / `map_available.csv` and aero-vloc
/// `map_metadata.txt`, with image sizes known for some names and not others.
pub fn map_index(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let size_of = |name: &str| {
        let h = name.bytes().fold(7u32, |h, b| h.wrapping_mul(31).wrapping_add(u32::from(b)));
        (h % 4 != 0).then_some((1 + h % 2000, 1 + (h >> 11) % 2000))
    };
    let csv = parse_map_csv_index(&text, size_of);
    if let Ok(i) = &csv {
        check_index(i);
    }
    assert_eq!(
        csv.as_ref().ok().map(|i| &i.tiles),
        parse_map_csv(&text, size_of).as_ref().ok(),
        "parse_map_csv disagrees with parse_map_csv_index"
    );
    if let Ok(i) = parse_map_metadata_txt(&text, size_of) {
        check_index(&i);
    }
}

fn check_index(i: &TileIndex) {
    let mut names: Vec<&str> = i
        .tiles
        .iter()
        .map(|t| t.name.as_str())
        .chain(i.missing.iter().map(String::as_str))
        .collect();
    let n = names.len();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), n, "a tile name is listed twice");
    for t in &i.tiles {
        assert!(!t.name.is_empty(), "empty tile name");
        t.validate().expect("an accepted index tile validates");
    }
}

/// Reference images (PNG, JPEG, TIFF as the `image` crate reads them) with
/// their no-data mask (alpha, GDAL_NODATA, refused TIFF mask images).
pub fn reference_image(data: &[u8]) {
    let dims = image::ImageReader::new(std::io::Cursor::new(data))
        .with_guessed_format()
        .ok()
        .and_then(|r| r.into_dimensions().ok());
    match dims {
        Some((w, h)) if u64::from(w) * u64::from(h) <= REFERENCE_MAX_PIXELS => {}
        _ => return,
    }
    let whole = decode_reference_image(data, "fuzz reference");
    if let Ok((rgb, mask)) = &whole {
        assert_eq!(Some(rgb.dimensions()), dims, "decoded size is not the header's");
        if let Some(m) = mask {
            let (w, h) = rgb.dimensions();
            let all = m.count(0, 0, w, h);
            assert!(all > 0 && u64::from(all) <= u64::from(w) * u64::from(h), "mask count {all}");
        }
    }
    tiff_windows(data, whole.ok().map(|(rgb, _)| rgb));
}

/// A TIFF read by window (`region::window`): every band of rows it gives
/// is the whole decode's `whole` where that succeeded.
fn tiff_windows(data: &[u8], whole: Option<image::RgbImage>) {
    use skyloc::region::window::Windows;
    let Ok(Some(mut w)) = Windows::open(std::io::Cursor::new(data), "fuzz tiff") else { return };
    let (width, height) = w.dimensions();
    let step = height.div_ceil(3).max(1);
    for y0 in (0..height).step_by(step as usize) {
        let y1 = (y0 + step).min(height);
        let Ok(rows) = w.rows(y0, y1) else { continue };
        assert_eq!((rows.width(), rows.height()), (width, y1 - y0), "a band of the wrong size");
        if let Some(img) = &whole {
            let want = image::imageops::crop_imm(img, 0, y0, width, y1 - y0).to_image();
            assert!(rows.to_rgb8() == want, "rows {y0}..{y1} differ from the whole decode");
        }
    }
}

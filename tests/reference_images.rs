//! Photos whose correct reading is known: the real Brighton Beach DJI photos
//! against their ground_truth.csv, the aero-vloc and OrthoLoC query images,
//! and small synthetic images with each EXIF orientation.
//!
//! Real data is read from `$SKYLOC_DATA`, else `<repo>/../shared/data`;
//! a missing folder fails the test.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;
#[path = "common/png.rs"]
mod png;
use data::read;
use png::png_chunk;

use std::time::Instant;

use skyloc::imagery::photo::{decode_photo, read_metadata, ImageFormat, Limits};

struct GroundTruth {
    filename: String,
    width: u32,
    height: u32,
    lat: f64,
    lon: f64,
    abs_alt: f64,
    rel_alt: f64,
    gimbal: [f64; 3],
    flight: [f64; 3],
    datetime: String,
    focal: f64,
    focal35: f64,
    model: String,
}

fn ground_truth() -> Vec<GroundTruth> {
    let text = String::from_utf8(read("brighton-beach/ground_truth.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"))
    };
    let c = [
        "filename",
        "width",
        "height",
        "latitude",
        "longitude",
        "abs_altitude_m",
        "rel_altitude_m",
        "gimbal_roll_deg",
        "gimbal_yaw_deg",
        "gimbal_pitch_deg",
        "flight_roll_deg",
        "flight_yaw_deg",
        "flight_pitch_deg",
        "datetime_original",
        "focal_length_mm",
        "focal_35mm_equiv",
        "camera_model",
    ]
    .map(col);
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let num = |i: usize| f[c[i]].parse::<f64>().unwrap();
            GroundTruth {
                filename: f[c[0]].to_string(),
                width: f[c[1]].parse().unwrap(),
                height: f[c[2]].parse().unwrap(),
                lat: num(3),
                lon: num(4),
                abs_alt: num(5),
                rel_alt: num(6),
                gimbal: [num(7), num(8), num(9)],
                flight: [num(10), num(11), num(12)],
                datetime: f[c[13]].to_string(),
                focal: num(14),
                focal35: num(15),
                model: f[c[16]].to_string(),
            }
        })
        .collect()
}

fn assert_close(what: &str, got: Option<f64>, want: f64, tol: f64) {
    let got = got.unwrap_or_else(|| panic!("{what}: missing, expected {want}"));
    assert!((got - want).abs() <= tol, "{what}: got {got}, expected {want} (tolerance {tol})");
}

#[test]
fn brighton_metadata_matches_ground_truth() {
    let rows = ground_truth();
    assert_eq!(rows.len(), 12, "ground_truth.csv should list the 12 published photos");
    for gt in &rows {
        let bytes = read(&format!("brighton-beach/images/{}", gt.filename));
        let m = read_metadata(&bytes, &Limits::default())
            .unwrap_or_else(|e| panic!("{}: {e}", gt.filename));
        let name = &gt.filename;
        assert_eq!(m.format, ImageFormat::Jpeg);
        assert_eq!((m.width, m.height), (gt.width, gt.height), "{name}");
        assert_eq!((m.width, m.height), (4000, 2250), "{name}");
        assert_eq!(m.orientation, 1, "{name}");
        let gps = m.gps.unwrap_or_else(|| panic!("{name}: no GPS"));
        assert_close(&format!("{name} latitude"), Some(gps.lat_deg), gt.lat, 1e-7);
        assert_close(&format!("{name} longitude"), Some(gps.lon_deg), gt.lon, 1e-7);
        assert!(gps.altitude_m.is_some(), "{name}: EXIF GPSAltitude");
        let dji = m.dji.unwrap_or_else(|| panic!("{name}: no DJI XMP"));
        let tol = 1e-9;
        assert_close(&format!("{name} abs alt"), dji.absolute_altitude_m, gt.abs_alt, tol);
        assert_close(&format!("{name} rel alt"), dji.relative_altitude_m, gt.rel_alt, tol);
        assert_close(&format!("{name} gimbal roll"), dji.gimbal_roll_deg, gt.gimbal[0], tol);
        assert_close(&format!("{name} gimbal yaw"), dji.gimbal_yaw_deg, gt.gimbal[1], tol);
        assert_close(&format!("{name} gimbal pitch"), dji.gimbal_pitch_deg, gt.gimbal[2], tol);
        assert_close(&format!("{name} flight roll"), dji.flight_roll_deg, gt.flight[0], tol);
        assert_close(&format!("{name} flight yaw"), dji.flight_yaw_deg, gt.flight[1], tol);
        assert_close(&format!("{name} flight pitch"), dji.flight_pitch_deg, gt.flight[2], tol);
        assert_close(&format!("{name} focal"), m.focal_length_mm, gt.focal, 1e-9);
        assert_close(&format!("{name} focal"), m.focal_length_mm, 3.61, 1e-9);
        assert_close(&format!("{name} focal 35"), m.focal_35mm_mm, gt.focal35, 1e-9);
        assert_close(&format!("{name} focal 35"), m.focal_35mm_mm, 20.0, 1e-9);
        assert_eq!(m.model.as_deref(), Some(gt.model.as_str()), "{name}");
        assert_eq!(m.model.as_deref(), Some("FC300S"), "{name}");
        assert_eq!(m.make.as_deref(), Some("DJI"), "{name}");
        assert_eq!(m.datetime_original.as_deref(), Some(gt.datetime.as_str()), "{name}");
        assert!(m.notes.is_empty(), "{name}: unexpected notes {:?}", m.notes);
    }
}

#[test]
fn brighton_photo_decodes_to_rgb() {
    let bytes = read("brighton-beach/images/DJI_0024.JPG");
    let start = Instant::now();
    let photo = decode_photo(&bytes, &Limits::default()).unwrap();
    let elapsed = start.elapsed();
    println!(
        "decode_photo DJI_0024.JPG ({} bytes): {:.1} ms (profile: {})",
        bytes.len(),
        elapsed.as_secs_f64() * 1e3,
        if cfg!(debug_assertions) { "debug/dev" } else { "release" }
    );
    assert_eq!(photo.image.dimensions(), (4000, 2250));
    assert_eq!(photo.image.as_raw().len(), 4000 * 2250 * 3);
    assert_eq!((photo.metadata.width, photo.metadata.height), (4000, 2250));
    let raw = photo.image.as_raw();
    let mean = raw.iter().map(|&b| u64::from(b)).sum::<u64>() as f64 / raw.len() as f64;
    assert!((20.0..235.0).contains(&mean), "implausible mean intensity {mean}");
}

#[test]
fn brighton_photo_with_mpf_preview_decodes_main_image() {
    let bytes = read("brighton-beach/images/DJI_0018.JPG");
    let photo = decode_photo(&bytes, &Limits::default()).unwrap();
    assert_eq!(photo.image.dimensions(), (4000, 2250));
}

#[test]
fn aero_vloc_query_decodes_without_metadata() {
    let bytes = read("aero-vloc-sample/queries/0.jpg");
    let photo = decode_photo(&bytes, &Limits::default()).unwrap();
    println!("aero-vloc queries/0.jpg: {}", serde_json::to_string(&photo.metadata).unwrap());
    assert_eq!(photo.image.dimensions(), (4004, 2662));
    let m = &photo.metadata;
    assert_eq!((m.format, m.orientation), (ImageFormat::Jpeg, 1));
    assert_eq!((m.gps, m.dji, m.focal_length_mm, m.focal_35mm_mm), (None, None, None, None));
    assert_eq!((m.make.as_deref(), m.model.as_deref()), (None, None));
}

#[test]
fn ortholoc_query_decodes_without_metadata() {
    let bytes = read("ortholoc-demo/query/urban_residential.jpg");
    let photo = decode_photo(&bytes, &Limits::default()).unwrap();
    println!("ortholoc urban_residential.jpg: {}", serde_json::to_string(&photo.metadata).unwrap());
    assert_eq!(photo.image.dimensions(), (1024, 768));
    let m = &photo.metadata;
    assert_eq!((m.gps, m.dji, m.focal_length_mm), (None, None, None));
    assert_eq!(m.orientation, 1);
}

#[test]
fn real_pngs_decode_with_alpha_dropped() {
    let ortho =
        decode_photo(&read("brighton-beach/reference/orthophoto.png"), &Limits::default()).unwrap();
    assert_eq!(ortho.metadata.format, ImageFormat::Png);
    assert_eq!(ortho.image.dimensions(), (212, 212));
    let tile = decode_photo(&read("aero-vloc-sample/map/0.png"), &Limits::default()).unwrap();
    assert_eq!(tile.image.dimensions(), (1280, 1230));
}

// ---- EXIF orientation on synthetic images ----------------------------------

/// A big-endian TIFF block with one IFD0 entry: Orientation = `o`.
fn orientation_tiff(o: u16) -> Vec<u8> {
    let mut t = b"MM\0\x2a\0\0\0\x08".to_vec();
    t.extend_from_slice(&1u16.to_be_bytes());
    t.extend_from_slice(&0x0112u16.to_be_bytes());
    t.extend_from_slice(&3u16.to_be_bytes());
    t.extend_from_slice(&1u32.to_be_bytes());
    t.extend_from_slice(&o.to_be_bytes());
    t.extend_from_slice(&[0, 0]);
    t.extend_from_slice(&0u32.to_be_bytes());
    t
}

fn splice_jpeg_exif(jpeg: &[u8], tiff: &[u8]) -> Vec<u8> {
    assert_eq!(&jpeg[..2], b"\xff\xd8");
    let mut out = jpeg[..2].to_vec();
    out.extend_from_slice(b"\xff\xe1");
    out.extend_from_slice(&u16::try_from(2 + 6 + tiff.len()).unwrap().to_be_bytes());
    out.extend_from_slice(b"Exif\0\0");
    out.extend_from_slice(tiff);
    out.extend_from_slice(&jpeg[2..]);
    out
}

fn splice_png_exif(png: &[u8], tiff: &[u8]) -> Vec<u8> {
    let ihdr_end = 8 + 8 + 13 + 4;
    let mut out = png[..ihdr_end].to_vec();
    out.extend_from_slice(&png_chunk(b"eXIf", tiff));
    out.extend_from_slice(&png[ihdr_end..]);
    out
}

/// The stored pixel shown at displayed `(x, y)` for EXIF orientation `o`,
/// for a stored image `w` × `h` (TIFF 6.0 / EXIF 2.3 Orientation table).
fn stored_for_displayed(o: u16, x: u32, y: u32, w: u32, h: u32) -> (u32, u32) {
    match o {
        1 => (x, y),
        2 => (w - 1 - x, y),
        3 => (w - 1 - x, h - 1 - y),
        4 => (x, h - 1 - y),
        5 => (y, x),
        6 => (y, h - 1 - x),
        7 => (w - 1 - y, h - 1 - x),
        8 => (w - 1 - y, x),
        _ => unreachable!(),
    }
}

fn displayed_size(o: u16, w: u32, h: u32) -> (u32, u32) {
    if o >= 5 {
        (h, w)
    } else {
        (w, h)
    }
}

#[test]
fn png_orientation_all_eight_cases_pixel_exact() {
    let (w, h) = (5u32, 3u32);
    let stored =
        image::RgbImage::from_fn(w, h, |x, y| image::Rgb([x as u8 * 40, y as u8 * 60 + 10, 7]));
    let mut png = Vec::new();
    stored.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
    for o in 1..=8u16 {
        let bytes = splice_png_exif(&png, &orientation_tiff(o));
        let meta = read_metadata(&bytes, &Limits::default()).unwrap();
        assert_eq!(meta.orientation, o);
        assert_eq!((meta.width, meta.height), displayed_size(o, w, h), "orientation {o}");
        let photo = decode_photo(&bytes, &Limits::default()).unwrap();
        let (dw, dh) = displayed_size(o, w, h);
        assert_eq!(photo.image.dimensions(), (dw, dh), "orientation {o}");
        for y in 0..dh {
            for x in 0..dw {
                let (sx, sy) = stored_for_displayed(o, x, y, w, h);
                assert_eq!(
                    photo.image.get_pixel(x, y),
                    stored.get_pixel(sx, sy),
                    "orientation {o} at ({x}, {y})"
                );
            }
        }
    }
}

#[test]
fn jpeg_orientation_all_eight_cases() {
    const BLOCK: u32 = 16;
    let (bw, bh) = (4u32, 3u32);
    let colour =
        |bx: u32, by: u32| image::Rgb([(bx * 80) as u8, (by * 120) as u8, 200 - (bx * 50) as u8]);
    let stored =
        image::RgbImage::from_fn(bw * BLOCK, bh * BLOCK, |x, y| colour(x / BLOCK, y / BLOCK));
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 100)
        .encode_image(&stored)
        .unwrap();
    for o in 1..=8u16 {
        let bytes = splice_jpeg_exif(&jpeg, &orientation_tiff(o));
        let photo = decode_photo(&bytes, &Limits::default()).unwrap();
        assert_eq!(photo.metadata.orientation, o);
        let (dbw, dbh) = displayed_size(o, bw, bh);
        assert_eq!(photo.image.dimensions(), (dbw * BLOCK, dbh * BLOCK), "orientation {o}");
        for by in 0..dbh {
            for bx in 0..dbw {
                let (sbx, sby) = stored_for_displayed(o, bx, by, bw, bh);
                let got = photo.image.get_pixel(bx * BLOCK + BLOCK / 2, by * BLOCK + BLOCK / 2);
                let want = colour(sbx, sby);
                for c in 0..3 {
                    let d = (i32::from(got[c]) - i32::from(want[c])).abs();
                    assert!(
                        d <= 12,
                        "orientation {o} block ({bx}, {by}): got {got:?}, want {want:?}"
                    );
                }
            }
        }
    }
}

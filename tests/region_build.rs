//! Building a region through the library (`region::build`, the code path of
//! `skyloc bundle` and of the page's build) on real data, and several
//! bundles searched as one (`Bundle::union`, the page's active regions).
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;
#[path = "common/model.rs"]
mod model;

use std::io::Cursor;

use model::extractor;
use skyloc::geo::georef::{DiskFolder, FileSet, MemoryFiles, RegionOptions};
use skyloc::imagery::photo::Limits;
use skyloc::pipeline::localize::{Localizer, LocateOptions, LocateStatus, Silent};
use skyloc::region::build::{build_bundle, plan_build, BuildOptions, BuildProgress, RegionInput};
use skyloc::region::bundle::{Bundle, BundleLimits};
use skyloc::ErrorKind;

fn options() -> BuildOptions {
    BuildOptions { max_keypoints: 128, ..BuildOptions::default() }
}

/// One region named `name` of `files`, cut at `sides` (metres).
fn region<'a>(name: &str, files: &'a dyn FileSet, sides: &[f64]) -> [RegionInput<'a>; 1] {
    [RegionInput {
        name: name.into(),
        files,
        options: RegionOptions::default(),
        sides_m: sides.to_vec(),
    }]
}

/// The bundle of one region of `files` cut at `sides`, and the progress seen.
fn build(name: &str, files: &dyn FileSet, sides: &[f64]) -> (Vec<u8>, Vec<BuildProgress>) {
    let input = region(name, files, sides);
    let plan = plan_build(&input, &options()).expect("plan");
    let mut seen = Vec::new();
    let built = build_bundle(&extractor(), &input, &plan, Cursor::new(Vec::new()), &mut |p| {
        seen.push(p.clone());
        Ok(())
    })
    .expect("build");
    (built.sink.into_inner(), seen)
}

/// The Brighton reference folder's files in memory, as the page hands them over.
fn brighton_in_memory() -> MemoryFiles {
    let mut files = MemoryFiles::new("dropped files");
    for name in ["orthophoto.png", "orthophoto.tif", "orthophoto_georef.json"] {
        files.insert(name, data::read(&format!("brighton-beach/reference/{name}")));
    }
    files
}

#[test]
fn files_in_memory_build_the_same_bundle_as_the_folder_on_disk() {
    let disk = DiskFolder::open(&data::data_dir().join("brighton-beach/reference")).unwrap();
    let (from_disk, progress) = build("brighton-beach", &disk, &[100.0]);
    let (from_memory, _) = build("brighton-beach", &brighton_in_memory(), &[100.0]);
    assert_eq!(from_disk, from_memory, "the same files must give the same bytes");
    // 2 × 2 tiles at 100 m; progress after each, ending at the plan's total.
    let done: Vec<usize> = progress.iter().map(|p| p.done).collect();
    assert_eq!(done, vec![1, 2, 3, 4]);
    assert!(progress.iter().all(|p| p.total == 4 && p.image == "orthophoto.png"));
    let b = Bundle::from_bytes(&from_memory, &BundleLimits::default()).unwrap();
    assert_eq!(b.len(), 4);
    b.verify().unwrap();
}

#[test]
fn the_bundle_is_the_same_bytes_whatever_the_thread_count() {
    let files = brighton_in_memory();
    let input = region("b", &files, &[40.0]);
    let with = |threads: usize| {
        let opts = BuildOptions { threads, ..options() };
        let plan = plan_build(&input, &opts).unwrap();
        let mut done = Vec::new();
        let built = build_bundle(&extractor(), &input, &plan, Cursor::new(Vec::new()), &mut |p| {
            done.push(p.done);
            Ok(())
        })
        .unwrap();
        (built.sink.into_inner(), done)
    };
    let (one, done1) = with(1);
    let (three, done3) = with(3);
    assert_eq!(one, three, "1 and 3 threads must write the same bundle");
    assert_eq!(done1, done3, "progress is reported per tile, in order, either way");
    assert_eq!(done3, (1..=25).collect::<Vec<_>>());
}

#[test]
fn shards_merged_in_order_are_the_one_shot_bundle() {
    let files = brighton_in_memory();
    let input = region("b", &files, &[40.0, 100.0]);
    let with = |shard: Option<(usize, usize)>| {
        let plan = plan_build(&input, &BuildOptions { shard, ..options() }).unwrap();
        let built =
            build_bundle(&extractor(), &input, &plan, Cursor::new(Vec::new()), &mut |_| Ok(()));
        (built.unwrap().sink.into_inner(), plan.tile_range())
    };
    let (whole, all) = with(None);
    assert_eq!(all, 0..29);
    let parts: Vec<(Vec<u8>, std::ops::Range<usize>)> =
        (0..3).map(|k| with(Some((k, 3)))).collect();
    assert_eq!(parts.iter().map(|p| p.1.clone()).collect::<Vec<_>>(), vec![0..9, 9..19, 19..29]);
    let open = |b: &[u8]| Bundle::from_bytes(b, &BundleLimits::default()).unwrap();
    let opened: Vec<Bundle> = parts.iter().map(|p| open(&p.0)).collect();
    assert_eq!(opened.iter().map(Bundle::len).sum::<usize>(), 29);
    let merged = skyloc::region::bundle::merge_into(&opened, Cursor::new(Vec::new())).unwrap();
    assert_eq!(merged.into_inner(), whole, "the merged parts must be the one-shot bundle's bytes");
    let e = plan_build(&input, &BuildOptions { shard: Some((3, 3)), ..options() }).unwrap_err();
    assert!(e.to_string().contains("part 4 of 3"), "{e}");
}

#[test]
fn a_geotiff_alone_is_decoded_and_cut_like_its_png_twin() {
    // The page's build decodes TIFF pixels too: the Brighton GeoTIFF holds the PNG's pixels.
    let mut tif = MemoryFiles::new("dropped files");
    tif.insert("orthophoto.tif", data::read("brighton-beach/reference/orthophoto.tif"));
    let (from_tif, _) = build("b", &tif, &[100.0]);
    let (from_png, _) = build("b", &brighton_in_memory(), &[100.0]);
    let (a, b) = (
        Bundle::from_bytes(&from_tif, &BundleLimits::default()).unwrap(),
        Bundle::from_bytes(&from_png, &BundleLimits::default()).unwrap(),
    );
    assert_eq!(a.len(), b.len());
    for id in 0..a.len() {
        assert_eq!(a.global(id), b.global(id), "tile {id}");
        assert_eq!(a.features(id).unwrap().keypoints, b.features(id).unwrap().keypoints);
    }
}

#[test]
fn a_cancel_stops_the_build_and_an_oversized_image_is_refused_before_decoding() {
    let files = brighton_in_memory();
    let input = region("b", &files, &[40.0]);
    let plan = plan_build(&input, &options()).unwrap();
    assert_eq!(plan.tiles(), 25);
    assert!(plan.skipped.iter().any(|s| s.file == "orthophoto.tif"), "{:?}", plan.skipped);
    let mut calls = 0;
    let e = build_bundle(&extractor(), &input, &plan, Cursor::new(Vec::new()), &mut |_| {
        calls += 1;
        if calls == 3 {
            return Err(skyloc::Error::bad_input("region build", "cancelled by the user"));
        }
        Ok(())
    })
    .unwrap_err();
    assert_eq!(calls, 3);
    assert!(e.to_string().contains("cancelled"), "{e}");

    let small = BuildOptions { max_image_pixels: 212 * 212 - 1, ..options() };
    let plan = plan_build(&input, &small).unwrap();
    let e = build_bundle(&extractor(), &input, &plan, Cursor::new(Vec::new()), &mut |_| Ok(()))
        .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Limits, "{e}");
    assert!(e.to_string().contains("reference image pixels"), "{e}");
}

#[test]
fn files_without_a_georeference_are_a_clear_error_naming_what_was_looked_for() {
    let mut files = MemoryFiles::new("dropped files");
    files.insert("holiday.jpg", data::read("brighton-beach/images/DJI_0019.JPG"));
    let input = region("x", &files, &[100.0]);
    let e = plan_build(&input, &options()).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::BadInput);
    assert!(e.to_string().contains("no georeferenced image found"), "{e}");
}

#[test]
fn a_union_searches_both_bundles_and_refuses_the_same_imagery_twice() {
    let (at40, _) = build("brighton-40", &brighton_in_memory(), &[40.0]);
    let (at100, _) = build("brighton-100", &brighton_in_memory(), &[100.0]);
    let open = |b: &[u8]| Bundle::from_bytes(b, &BundleLimits::default()).unwrap();
    let union = Bundle::union(vec![open(&at100), open(&at40)]).unwrap();
    assert_eq!(union.len(), 4 + 25);
    assert_eq!(union.regions(), ["brighton-100", "brighton-40"]);
    // Tile 4 of the union is tile 0 of the second part.
    let second = open(&at40);
    assert_eq!(union.features(4).unwrap().keypoints, second.features(0).unwrap().keypoints);
    assert_eq!(union.image(4).unwrap(), second.image(0).unwrap());
    assert_eq!(union.georef(4).unwrap().name, second.georef(0).unwrap().name);
    union.verify().unwrap();

    let twice = Bundle::union(vec![open(&at40), open(&at40)]).unwrap_err();
    assert!(twice.to_string().contains("same imagery at the same place"), "{twice}");

    // A photo over Brighton is localized against the union as against the 40 m bundle alone.
    let photo = data::read("brighton-beach/images/DJI_0033.JPG");
    let locate = |b: Bundle| {
        Localizer::new(extractor(), b)
            .unwrap()
            .locate(&photo, &Limits::default(), &LocateOptions::default(), &mut Silent)
            .unwrap()
    };
    let alone = locate(open(&at40));
    let both = locate(union);
    assert_eq!(alone.status, LocateStatus::Localized, "{:?}", alone.reason);
    assert_eq!(both.status, LocateStatus::Localized, "{:?}", both.reason);
    let at = |r: &skyloc::pipeline::localize::LocateReport| skyloc::geo::projection::LatLon {
        lat_deg: r.lat.unwrap(),
        lon_deg: r.lon.unwrap(),
    };
    let d = skyloc::pipeline::localize::horizontal_distance_m(at(&alone), at(&both)).unwrap();
    assert!(d < 3.0, "the union's fix is {d} m from the 40 m bundle's");
}

/// The bundle of the TIFF `name` alone (from `dir` of the shared data, with
/// `crs`), cut at `side` with `threads`, read whole or by window.
fn tiff_bundle(dir: &str, name: &str, crs: Option<&str>, side: f64, windowed: bool) -> Vec<u8> {
    let mut files = MemoryFiles::new("dropped files");
    files.insert(name, data::read(&format!("{dir}/{name}")));
    let mut input = region("r", &files, &[side]);
    input[0].options.crs_override = crs.map(|c| skyloc::geo::georef::Crs::parse(c).unwrap());
    let window_above_pixels = if windowed { 0 } else { u64::MAX };
    let opts = BuildOptions { window_above_pixels, threads: 2, ..options() };
    let plan = plan_build(&input, &opts).unwrap();
    build_bundle(&extractor(), &input, &plan, Cursor::new(Vec::new()), &mut |_| Ok(()))
        .unwrap()
        .sink
        .into_inner()
}

/// A TIFF read one row of tiles at a time gives the bytes of the whole
/// decode: the Brighton GeoTIFF (RGBA with transparent pixels, uncompressed
/// strips of 9 rows) and an OrthoLoC DOP (JPEG-compressed strips of 16 rows).
#[test]
fn a_tiff_read_by_window_gives_the_bundle_of_the_whole_image() {
    let brighton = |w| tiff_bundle("brighton-beach/reference", "orthophoto.tif", None, 40.0, w);
    let whole = brighton(false);
    assert_eq!(Bundle::from_bytes(&whole, &BundleLimits::default()).unwrap().len(), 25);
    assert!(whole == brighton(true), "the Brighton GeoTIFF by window differs");
    let dop = |w| {
        let name = "urban_residential_DOP.tif";
        tiff_bundle("ortholoc-demo/reference", name, Some("LOCAL"), 100.0, w)
    };
    assert!(dop(false) == dop(true), "the OrthoLoC DOP by window differs");
}

/// An uncompressed RGBA GeoTIFF in `tile × tile` tiles (a COG's layout),
/// UTM 15N at 0.5 m per pixel over Brighton, written by hand: seeded noise
/// with transparent rows `clear` (no data, alpha 0).
fn tiled_geotiff(width: u32, height: u32, tile: u32, clear: std::ops::Range<u32>) -> Vec<u8> {
    // Noise in blocks of 4 × 4 pixels, so that the network sees texture.
    let noise = |x: u32, y: u32| {
        let mut h = u64::from(x / 4).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ u64::from(y / 4).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
        h ^= h >> 29;
        h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
        (h >> 56) as u8
    };
    let (across, down) = (width.div_ceil(tile), height.div_ceil(tile));
    let mut pixels = vec![0u8; (width * height * 4) as usize];
    for (i, px) in pixels.chunks_exact_mut(4).enumerate() {
        let (x, y) = (i as u32 % width, i as u32 / width);
        let v = noise(x, y);
        px.copy_from_slice(&[v, v / 2 + 40, 255 - v, if clear.contains(&y) { 0 } else { 255 }]);
    }
    let mut tiles = Vec::new();
    for ty in 0..down {
        for tx in 0..across {
            let mut t = vec![0u8; (tile * tile * 4) as usize];
            for r in 0..tile {
                for c in 0..tile {
                    let (x, y) = (tx * tile + c, ty * tile + r);
                    if x < width && y < height {
                        let s = ((y * width + x) * 4) as usize;
                        let d = ((r * tile + c) * 4) as usize;
                        t[d..d + 4].copy_from_slice(&pixels[s..s + 4]);
                    }
                }
            }
            tiles.push(t);
        }
    }
    // Layout: header, tile data, then the IFD and its out-of-line values.
    let mut out = b"II*\0\0\0\0\0".to_vec();
    let mut offsets = Vec::new();
    for t in &tiles {
        offsets.push(out.len() as u32);
        out.extend_from_slice(t);
    }
    let n = tiles.len() as u32;
    let keys: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32615];
    let doubles = |v: &[f64]| v.iter().flat_map(|d| d.to_le_bytes()).collect::<Vec<u8>>();
    let longs = |v: &[u32]| v.iter().flat_map(|d| d.to_le_bytes()).collect::<Vec<u8>>();
    let shorts = |v: &[u16]| v.iter().flat_map(|d| d.to_le_bytes()).collect::<Vec<u8>>();
    // (tag, type, count, value bytes): type 3 SHORT, 4 LONG, 12 DOUBLE.
    let entries: Vec<(u16, u16, u32, Vec<u8>)> = vec![
        (256, 4, 1, longs(&[width])),
        (257, 4, 1, longs(&[height])),
        (258, 3, 4, shorts(&[8, 8, 8, 8])),
        (259, 3, 1, shorts(&[1])),
        (262, 3, 1, shorts(&[2])),
        (277, 3, 1, shorts(&[4])),
        (284, 3, 1, shorts(&[1])),
        (322, 4, 1, longs(&[tile])),
        (323, 4, 1, longs(&[tile])),
        (324, 4, n, longs(&offsets)),
        (325, 4, n, longs(&vec![tile * tile * 4; n as usize])),
        (338, 3, 1, shorts(&[2])),
        (33550, 12, 3, doubles(&[0.5, 0.5, 0.0])),
        (33922, 12, 6, doubles(&[0.0, 0.0, 0.0, 576_667.262_871, 5_188_223.147_7, 0.0])),
        (34735, 3, 16, shorts(&keys)),
    ];
    let ifd = out.len() as u32;
    out[4..8].copy_from_slice(&ifd.to_le_bytes());
    let mut extra = (ifd as usize + 2 + 12 * entries.len() + 4) as u32;
    let mut tail = Vec::new();
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for (tag, kind, count, bytes) in &entries {
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&kind.to_le_bytes());
        out.extend_from_slice(&count.to_le_bytes());
        if bytes.len() <= 4 {
            let mut v = bytes.clone();
            v.resize(4, 0);
            out.extend_from_slice(&v);
        } else {
            out.extend_from_slice(&extra.to_le_bytes());
            tail.extend_from_slice(bytes);
            extra += bytes.len() as u32;
        }
    }
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&tail);
    out
}

/// A tiled GeoTIFF (edge tiles cut short, no-data rows just above the
/// second row of tiles) read by window: its rows are the whole decode's, and
/// its bundle is the whole image's, keypoints near the no-data rows included.
#[test]
fn a_tiled_geotiff_read_by_window_gives_the_whole_image_and_its_bundle() {
    let tif = tiled_geotiff(300, 260, 64, 37..40);
    let whole = image::load_from_memory(&tif).unwrap().to_rgba8();
    let mut w = skyloc::region::window::Windows::open(Cursor::new(tif.clone()), "tiled")
        .unwrap()
        .expect("an RGBA tiled TIFF is read by window");
    assert_eq!(w.dimensions(), (300, 260));
    for (y0, y1) in [(0, 260), (30, 130), (250, 260), (63, 65)] {
        let rows = w.rows(y0, y1).unwrap().to_rgba8();
        let want = image::imageops::crop_imm(&whole, 0, y0, 300, y1 - y0).to_image();
        assert!(rows == want, "rows {y0}..{y1} differ from the whole decode");
    }
    assert!(w.rows(10, 261).is_err() && w.rows(5, 5).is_err());
    let mut files = MemoryFiles::new("dropped files");
    files.insert("tiled.tif", tif);
    let input = region("r", &files, &[40.0]);
    let bundle = |window_above_pixels| {
        let opts = BuildOptions { window_above_pixels, ..options() };
        let plan = plan_build(&input, &opts).unwrap();
        build_bundle(&extractor(), &input, &plan, Cursor::new(Vec::new()), &mut |_| Ok(()))
            .unwrap()
            .sink
            .into_inner()
    };
    let by_window = bundle(0);
    assert!(by_window == bundle(u64::MAX), "the tiled GeoTIFF's bundle by window differs");
    assert!(Bundle::from_bytes(&by_window, &BundleLimits::default()).unwrap().len() > 10);
}

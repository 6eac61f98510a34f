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

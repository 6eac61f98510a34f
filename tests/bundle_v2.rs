//! Region bundle format version 2 through the public API, on real data: the
//! Brighton orthophoto in 100 m tiles (4 tiles) with the committed model.
//! A photo gets the same report from a version-1 bundle, the same tiles in
//! version 2, its upgrade, and a version-2 file read lazily with no cache;
//! the same fix from the default `f16` global descriptors.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;
#[path = "common/model.rs"]
mod model;

use std::sync::{Arc, OnceLock};

use model::extractor;
use skyloc::geo::georef::{parse_sidecar_json, TileGeoref};
use skyloc::imagery::photo::Limits;
use skyloc::pipeline::localize::{Localizer, LocateOptions, Silent};
use skyloc::region::bundle::{
    upgrade_v1, v1, v2, write_bundle, Bundle, BundleLimits, BundleWriter, Counting, GlobalCoding,
    TileInput, TilingInfo,
};
use skyloc::region::reference::{decode_reference_image, describe_reference_image};

fn tiling() -> TilingInfo {
    TilingInfo::new(100.0, 0.5, 512)
}

/// The Brighton orthophoto's tiles, described once.
fn records() -> &'static [TileInput] {
    static R: OnceLock<Vec<TileInput>> = OnceLock::new();
    R.get_or_init(|| {
        let ortho = data::read("brighton-beach/reference/orthophoto.png");
        let sidecar = data::read("brighton-beach/reference/orthophoto_georef.json");
        let (img, nodata) = decode_reference_image(&ortho, "orthophoto.png").unwrap();
        let t = parse_sidecar_json(std::str::from_utf8(&sidecar).unwrap()).unwrap();
        let georef = TileGeoref::new("orthophoto", img.width(), img.height(), t).unwrap();
        describe_reference_image(
            &extractor(),
            &img,
            nodata.as_ref(),
            &georef,
            "brighton-beach",
            "orthophoto",
            &tiling(),
        )
        .unwrap()
    })
}

/// A writer of the version-1 values: `f32` global descriptors.
fn f32_writer<W: std::io::Write + std::io::Seek>(sink: W) -> BundleWriter<W> {
    let model = extractor().model().clone();
    BundleWriter::new(sink, &model, &tiling()).unwrap().global_coding(GlobalCoding::F32)
}

fn report(bundle: Bundle) -> serde_json::Value {
    let photo = data::read("brighton-beach/images/DJI_0033.JPG");
    let loc = Localizer::new(extractor(), bundle).unwrap();
    let r = loc.locate(&photo, &Limits::default(), &LocateOptions::default(), &mut Silent).unwrap();
    serde_json::to_value(&r).unwrap()
}

#[test]
fn a_photo_gets_the_same_report_from_v1_v2_its_upgrade_and_a_lazily_read_file() {
    let ex = extractor();
    let limits = BundleLimits::default();
    let old = v1::write(ex.model(), &tiling(), records()).unwrap();
    let mut w = f32_writer(std::io::Cursor::new(Vec::new()));
    for r in records() {
        w.add_tile(r).unwrap();
    }
    let new = w.finish().unwrap().into_inner();
    assert_eq!(upgrade_v1(&old).unwrap(), new, "the upgrade stores the same values");

    let path = std::env::temp_dir().join(format!("skyloc-bundle-v2-{}.skyb", std::process::id()));
    let mut w = f32_writer(std::fs::File::create(&path).unwrap());
    for r in records() {
        w.add_tile(r).unwrap();
    }
    drop(w.finish().unwrap());
    assert_eq!(std::fs::read(&path).unwrap(), new, "streamed to a file: the same bytes");
    let uncached = BundleLimits { cache_bytes: 0, ..limits };
    let from_file = Bundle::open_path(&path, &uncached).unwrap();
    std::fs::remove_file(&path).unwrap();

    let want = report(Bundle::from_bytes(&old, &limits).unwrap());
    assert_eq!(want["status"], "localized", "{want}");
    assert_eq!(report(Bundle::from_bytes(&new, &limits).unwrap()), want);
    assert_eq!(report(from_file), want);

    let half = write_bundle(ex.model(), &tiling(), records()).unwrap();
    let got = report(Bundle::from_bytes(&half, &limits).unwrap());
    for field in ["status", "top5_names", "confirming_tiles", "inliers"] {
        assert_eq!(got[field], want[field], "{field} with f16 global descriptors");
    }
    for field in ["lat", "lon"] {
        let d = (got[field].as_f64().unwrap() - want[field].as_f64().unwrap()).abs();
        assert!(d < 1e-7, "{field} moved {d}° with f16 global descriptors");
    }
}

#[test]
fn opening_a_real_bundle_reads_its_index_and_a_locate_reads_only_reranked_tiles() {
    let new = write_bundle(extractor().model(), &tiling(), records()).unwrap();
    let src = Arc::new(Counting::new(new.clone()));
    let bundle = Bundle::open(Box::new(src.clone()), &BundleLimits::default()).unwrap();
    let at_open = src.bytes_read();
    let header = v2::OnDiskHeader::decode(new[..64].try_into().unwrap()).unwrap();
    assert_eq!(at_open, v2::HEADER_BYTES + header.index_len, "the header and the index, once");
    let loc = Localizer::new(extractor(), bundle).unwrap();
    assert_eq!(src.bytes_read(), at_open, "the localizer needs only the index");
    let photo = data::read("brighton-beach/images/DJI_0033.JPG");
    loc.locate(&photo, &Limits::default(), &LocateOptions::default(), &mut Silent).unwrap();
    let images: u64 = (0..loc.bundle().len()).map(|id| records()[id].image.len() as u64).sum();
    assert!(
        src.bytes_read() <= new.len() as u64 - images,
        "a locate reads features blocks, never images"
    );
    let s = loc.bundle().cache_stats();
    assert!(s.entries >= 1 && s.entries <= loc.bundle().len(), "{s:?}");
}

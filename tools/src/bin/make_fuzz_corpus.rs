//! Writes the seed corpus of the fuzz targets (fuzz/targets.rs) into
//! fuzz/corpus/<target>/seed_*: small synthetic files made here, byte by
//! byte or with the `image` encoders, so that mutations start from inputs
//! that reach deep into each parser (EXIF GPS + DJI XMP, GeoKeys, GDAL_NODATA,
//! TIFF mask images, bundle tiles, every sidecar and index schema).
//!
//! `cargo run -p skyloc-tools --bin make_fuzz_corpus` (from the repository root). Files
//! whose names do not start with `seed_` (inputs libFuzzer found and
//! `cargo fuzz cmin` kept) are left alone.

use std::path::Path;

#[path = "../../../tests/common/png.rs"]
mod png_pieces;
use png_pieces::png_chunk;

use skyloc::geo::georef::{Crs, GeoTransform, TileGeoref};
use skyloc::region::bundle::{write_bundle, ModelIdentity, TileInput, TilingInfo};

/// Named seed files of one target.
type Seeds = Vec<(&'static str, Vec<u8>)>;

fn main() {
    let root = Path::new("fuzz/corpus");
    let sets: [(&str, Seeds); 7] = [
        ("photo", photo_seeds()),
        ("bundle", bundle_seeds()),
        ("geotiff", geotiff_seeds()),
        ("world_file", world_file_seeds()),
        ("sidecar_json", sidecar_seeds()),
        ("map_index", map_index_seeds()),
        ("reference_image", reference_seeds()),
    ];
    for (target, seeds) in sets {
        let dir = root.join(target);
        std::fs::create_dir_all(&dir).unwrap();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.file_name().unwrap().to_string_lossy().starts_with("seed_") {
                std::fs::remove_file(p).unwrap();
            }
        }
        for (name, bytes) in seeds {
            assert!(bytes.len() <= 16 << 10, "{target}/{name}: {} bytes", bytes.len());
            std::fs::write(dir.join(format!("seed_{name}")), bytes).unwrap();
        }
    }
}

// ---------------------------------------------------------------- TIFF ----

/// A TIFF field value; `Ifd(i)` is the offset of IFD `i`, `Blob(k)` that of
/// pixel blob `k` (both LONG).
#[derive(Clone)]
enum V {
    Byte(Vec<u8>),
    Ascii(&'static str),
    Short(Vec<u16>),
    Long(Vec<u32>),
    Rational(Vec<(u32, u32)>),
    Double(Vec<f64>),
    Ifd(usize),
    Blob(usize),
}

impl V {
    fn ty_count(&self) -> (u16, u32) {
        match self {
            V::Byte(v) => (1, v.len() as u32),
            V::Ascii(s) => (2, s.len() as u32 + 1),
            V::Short(v) => (3, v.len() as u32),
            V::Long(v) => (4, v.len() as u32),
            V::Rational(v) => (5, v.len() as u32),
            V::Double(v) => (12, v.len() as u32),
            V::Ifd(_) | V::Blob(_) => (4, 1),
        }
    }

    fn bytes(&self, be: bool, ifds: &[u32], blobs: &[u32]) -> Vec<u8> {
        let u16b = |x: u16| if be { x.to_be_bytes() } else { x.to_le_bytes() };
        let u32b = |x: u32| if be { x.to_be_bytes() } else { x.to_le_bytes() };
        match self {
            V::Byte(v) => v.clone(),
            V::Ascii(s) => [s.as_bytes(), &[0]].concat(),
            V::Short(v) => v.iter().flat_map(|&x| u16b(x)).collect(),
            V::Long(v) => v.iter().flat_map(|&x| u32b(x)).collect(),
            V::Rational(v) => v.iter().flat_map(|&(n, d)| [u32b(n), u32b(d)].concat()).collect(),
            V::Double(v) => {
                v.iter().flat_map(|&x| if be { x.to_be_bytes() } else { x.to_le_bytes() }).collect()
            }
            V::Ifd(i) => u32b(ifds[*i]).to_vec(),
            V::Blob(k) => u32b(blobs[*k]).to_vec(),
        }
    }
}

struct Ifd {
    entries: Vec<(u16, V)>,
    next: Option<usize>,
}

fn ifd(entries: Vec<(u16, V)>) -> Ifd {
    Ifd { entries, next: None }
}

/// A classic TIFF: header, the IFDs in order (IFD 0 first) each followed by
/// its out-of-line values, then the blobs.
fn tiff(be: bool, ifds: &[Ifd], blobs: &[Vec<u8>]) -> Vec<u8> {
    let even = |n: usize| n + n % 2;
    let mut pos = 8usize;
    let mut ifd_at = Vec::new();
    for d in ifds {
        ifd_at.push(pos as u32);
        pos += 2 + 12 * d.entries.len() + 4;
        for (_, v) in &d.entries {
            let len = v.bytes(be, &[0; 64], &[0; 64]).len();
            if len > 4 {
                pos += even(len);
            }
        }
    }
    let mut blob_at = Vec::new();
    for b in blobs {
        blob_at.push(pos as u32);
        pos += even(b.len());
    }
    let u16b = |x: u16| if be { x.to_be_bytes() } else { x.to_le_bytes() };
    let u32b = |x: u32| if be { x.to_be_bytes() } else { x.to_le_bytes() };
    let mut out = if be { b"MM\0\x2a".to_vec() } else { b"II\x2a\0".to_vec() };
    out.extend(u32b(ifd_at[0]));
    for d in ifds {
        let mut entries: Vec<&(u16, V)> = d.entries.iter().collect();
        entries.sort_by_key(|e| e.0);
        let mut data_at = out.len() + 2 + 12 * entries.len() + 4;
        let mut data = Vec::new();
        out.extend(u16b(entries.len() as u16));
        for (tag, v) in entries {
            let (ty, count) = v.ty_count();
            let mut b = v.bytes(be, &ifd_at, &blob_at);
            out.extend(u16b(*tag));
            out.extend(u16b(ty));
            out.extend(u32b(count));
            if b.len() <= 4 {
                b.resize(4, 0);
                out.extend(b);
            } else {
                out.extend(u32b(data_at as u32));
                data_at += even(b.len());
                if b.len() % 2 == 1 {
                    b.push(0);
                }
                data.extend(b);
            }
        }
        out.extend(u32b(d.next.map_or(0, |i| ifd_at[i])));
        out.extend(data);
    }
    for b in blobs {
        out.extend(b);
        if b.len() % 2 == 1 {
            out.push(0);
        }
    }
    assert_eq!(out.len(), pos);
    out
}

/// The baseline tags of an uncompressed, one-strip image whose pixels are blob `blob`.
fn image_tags(w: u32, h: u32, bits: &[u16], photometric: u16, blob: usize) -> Vec<(u16, V)> {
    let bytes = w * h * bits.iter().map(|&b| u32::from(b) / 8).sum::<u32>();
    let mut t = vec![
        (256, V::Long(vec![w])),
        (257, V::Short(vec![h as u16])),
        (258, V::Short(bits.to_vec())),
        (259, V::Short(vec![1])),
        (262, V::Short(vec![photometric])),
        (273, V::Blob(blob)),
        (277, V::Short(vec![bits.len() as u16])),
        (278, V::Long(vec![h])),
        (279, V::Long(vec![bytes])),
    ];
    if bits.len() == 4 {
        t.push((338, V::Short(vec![2])));
    }
    t
}

fn pixels(n: usize, seed: u8) -> Vec<u8> {
    (0..n).map(|i| (i as u8).wrapping_mul(37).wrapping_add(seed)).collect()
}

const SCALE: u16 = 33550;
const TIEPOINT: u16 = 33922;
const TRANSFORMATION: u16 = 34264;
const GEOKEYS: u16 = 34735;
const NODATA: u16 = 42113;

fn utm_keys(epsg: u16, point: bool) -> V {
    V::Short(vec![
        1,
        1,
        0,
        4,
        1024,
        0,
        1,
        1,
        1025,
        0,
        1,
        1 + u16::from(point),
        3072,
        0,
        1,
        epsg,
        3076,
        0,
        1,
        9001,
    ])
}

fn wgs84_keys() -> V {
    V::Short(vec![1, 1, 0, 4, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326, 2054, 0, 1, 9102])
}

fn geotiff_seeds() -> Seeds {
    let (w, h) = (4u32, 2u32);
    let px = pixels((w * h) as usize, 3);
    let utm_tie = || {
        vec![
            (SCALE, V::Double(vec![0.5, 0.25, 0.0])),
            (TIEPOINT, V::Double(vec![0.0, 0.0, 0.0, 576667.0, 5188223.0, 0.0])),
        ]
    };
    let with = |mut base: Vec<(u16, V)>, extra: Vec<(u16, V)>| {
        base.extend(extra);
        base
    };
    let gray = || image_tags(w, h, &[8], 1, 0);
    let mut seeds = vec![
        (
            "utm15_le.tif",
            tiff(
                false,
                &[ifd(with(gray(), with(utm_tie(), vec![(GEOKEYS, utm_keys(32615, false))])))],
                std::slice::from_ref(&px),
            ),
        ),
        (
            "utm33s_point_be.tif",
            tiff(
                true,
                &[ifd(with(gray(), with(utm_tie(), vec![(GEOKEYS, utm_keys(32733, true))])))],
                std::slice::from_ref(&px),
            ),
        ),
        (
            "wgs84_nodata.tif",
            tiff(
                false,
                &[ifd(with(
                    gray(),
                    vec![
                        (SCALE, V::Double(vec![1e-5, 1e-5, 0.0])),
                        (TIEPOINT, V::Double(vec![0.0, 0.0, 0.0, -0.1, 51.5, 0.0])),
                        (GEOKEYS, wgs84_keys()),
                        (NODATA, V::Ascii("0")),
                    ],
                ))],
                std::slice::from_ref(&px),
            ),
        ),
        (
            "webmercator_matrix.tif",
            tiff(
                false,
                &[ifd(with(
                    gray(),
                    vec![
                        (
                            TRANSFORMATION,
                            V::Double(vec![
                                0.3, 0.0, 0.0, 1000.0, 0.0, -0.3, 0.0, 6700000.0, 0.0, 0.0, 0.0,
                                0.0, 0.0, 0.0, 0.0, 1.0,
                            ]),
                        ),
                        (GEOKEYS, utm_keys(3857, false)),
                        (NODATA, V::Ascii("-9999")),
                    ],
                ))],
                std::slice::from_ref(&px),
            ),
        ),
        (
            "local_metric_tagged_4326_jpeg_nodata.tif",
            tiff(
                false,
                &[ifd(vec![
                    (256, V::Long(vec![1024])),
                    (257, V::Long(vec![1])),
                    (258, V::Short(vec![8])),
                    (259, V::Short(vec![7])),
                    (262, V::Short(vec![1])),
                    (273, V::Blob(0)),
                    (278, V::Long(vec![1])),
                    (279, V::Long(vec![4])),
                    (SCALE, V::Double(vec![0.18, 0.18, 0.0])),
                    (TIEPOINT, V::Double(vec![0.0, 0.0, 0.0, -92.8, 92.8, 0.0])),
                    (GEOKEYS, V::Short(vec![1, 1, 0, 2, 1024, 0, 1, 2, 2048, 0, 1, 4326])),
                    (NODATA, V::Ascii("nan")),
                ])],
                &[b"\xff\xd8\xff\xd9".to_vec()],
            ),
        ),
    ];
    // An RGB image with a GDAL mask image (NewSubfileType 4) as IFD 1.
    let mut rgb = ifd(with(
        image_tags(w, h, &[8, 8, 8], 2, 0),
        with(utm_tie(), vec![(GEOKEYS, utm_keys(32615, false))]),
    ));
    rgb.next = Some(1);
    let mut mask = image_tags(w, h, &[8], 4, 1);
    mask.push((254, V::Long(vec![4])));
    seeds.push((
        "rgb_with_mask.tif",
        tiff(false, &[rgb, ifd(mask)], &[pixels(24, 9), vec![255; 8]]),
    ));
    // GeoKeys that point into other tags and a user-defined CRS.
    seeds.push((
        "user_defined_keys.tif",
        tiff(
            true,
            &[ifd(with(
                gray(),
                with(
                    utm_tie(),
                    vec![
                        (
                            GEOKEYS,
                            V::Short(vec![
                                1, 1, 0, 3, 1024, 0, 1, 1, 3072, 0, 1, 32767, 3073, 34737, 5, 0,
                            ]),
                        ),
                        (34737, V::Ascii("UTM|")),
                    ],
                ),
            ))],
            &[px],
        ),
    ));
    seeds
}

fn reference_seeds() -> Seeds {
    let (w, h) = (6u32, 4u32);
    let mut rgb = pixels((w * h * 3) as usize, 1);
    rgb[..6].fill(0); // two black pixels: no data under GDAL_NODATA 0
    let gray16: Vec<u8> = (0..w * h).flat_map(|i| ((i * 2731) as u16).to_le_bytes()).collect();
    let rgba = image::RgbaImage::from_fn(w, h, |x, y| {
        image::Rgba([(x * 40) as u8, (y * 60) as u8, 7, if x == 0 { 0 } else { 255 }])
    });
    let mut rgba_png = Vec::new();
    image::DynamicImage::ImageRgba8(rgba)
        .write_to(&mut std::io::Cursor::new(&mut rgba_png), image::ImageFormat::Png)
        .unwrap();
    let mut masked = ifd(image_tags(w, h, &[8, 8, 8], 2, 0));
    masked.next = Some(1);
    let mut mask = image_tags(w, h, &[8], 4, 1);
    mask.push((254, V::Long(vec![4])));
    let mut four = image_tags(w, h, &[8, 8, 8, 8], 2, 0);
    four.push((NODATA, V::Ascii("255")));
    vec![
        ("rgba_transparent.png", rgba_png),
        ("rgb.jpg", jpeg(&small_rgb(16, 8), 80)),
        ("rgb_nodata0.tif", {
            let mut t = image_tags(w, h, &[8, 8, 8], 2, 0);
            t.push((NODATA, V::Ascii("0")));
            tiff(false, &[ifd(t)], &[rgb.clone()])
        }),
        ("gray16_nodata_be.tif", {
            let mut t = image_tags(w, h, &[16], 1, 0);
            t.push((NODATA, V::Ascii("2731")));
            let be: Vec<u8> = gray16.chunks(2).flat_map(|c| [c[1], c[0]]).collect();
            tiff(true, &[ifd(t)], &[be])
        }),
        ("rgba_nodata255.tif", tiff(false, &[ifd(four)], &[pixels((w * h * 4) as usize, 5)])),
        ("rgb_with_mask.tif", tiff(false, &[masked, ifd(mask)], &[rgb, vec![0; (w * h) as usize]])),
    ]
}

// ---------------------------------------------------------------- photos --

fn small_rgb(w: u32, h: u32) -> image::RgbImage {
    image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 13) as u8, (y * 29) as u8, ((x ^ y) * 7) as u8])
    })
}

fn jpeg(img: &image::RgbImage, quality: u8) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode_image(img)
        .unwrap();
    out
}

fn png(img: image::DynamicImage) -> Vec<u8> {
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png).unwrap();
    out
}

/// `png` with `chunks` inserted right after IHDR.
fn png_with(png: &[u8], chunks: &[Vec<u8>]) -> Vec<u8> {
    let ihdr_end = 8 + 8 + 13 + 4;
    let mut out = png[..ihdr_end].to_vec();
    for c in chunks {
        out.extend_from_slice(c);
    }
    out.extend_from_slice(&png[ihdr_end..]);
    out
}

/// `jpeg` with APP1 segments `segments` (prefix + payload) right after SOI.
fn jpeg_with(jpeg: &[u8], segments: &[Vec<u8>]) -> Vec<u8> {
    let mut out = jpeg[..2].to_vec();
    for s in segments {
        out.extend_from_slice(b"\xff\xe1");
        out.extend_from_slice(&((s.len() + 2) as u16).to_be_bytes());
        out.extend_from_slice(s);
    }
    out.extend_from_slice(&jpeg[2..]);
    out
}

/// An EXIF block (a TIFF): IFD0 with Make, Model, Orientation, pointers to
/// the Exif IFD (DateTimeOriginal, FocalLength, FocalLengthIn35mmFilm) and
/// the GPS IFD (N/E DMS, altitude).
fn exif(be: bool, orientation: u16, lat_ref: &'static str, lon_ref: &'static str) -> Vec<u8> {
    let ifd0 = ifd(vec![
        (0x010F, V::Ascii("DJI")),
        (0x0110, V::Ascii("FC3582")),
        (0x0112, V::Short(vec![orientation])),
        (0x8769, V::Ifd(1)),
        (0x8825, V::Ifd(2)),
    ]);
    let exif_ifd = ifd(vec![
        (0x9003, V::Ascii("2024:05:17 10:42:07")),
        (0x920A, V::Rational(vec![(672, 100)])),
        (0xA405, V::Short(vec![24])),
    ]);
    let gps = ifd(vec![
        (0x0000, V::Byte(vec![2, 3, 0, 0])),
        (0x0001, V::Ascii(lat_ref)),
        (0x0002, V::Rational(vec![(50, 1), (49, 1), (3123, 100)])),
        (0x0003, V::Ascii(lon_ref)),
        (0x0004, V::Rational(vec![(0, 1), (8, 1), (1587, 100)])),
        (0x0005, V::Byte(vec![0])),
        (0x0006, V::Rational(vec![(15234, 100)])),
    ]);
    tiff(be, &[ifd0, exif_ifd, gps], &[])
}

const DJI_XMP: &str = r#"<?xpacket begin="" id="W5M0MpCehiHzreSzNTczkc9d"?>
<x:xmpmeta xmlns:x="adobe:ns:meta/">
 <rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">
  <rdf:Description rdf:about="" xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/"
   drone-dji:AbsoluteAltitude="+152.34"
   drone-dji:RelativeAltitude="+40.10"
   drone-dji:GimbalRollDegree="+0.00"
   drone-dji:GimbalYawDegree="-132.30"
   drone-dji:GimbalPitchDegree="-89.90"
   drone-dji:FlightRollDegree="+1.20"
   drone-dji:FlightYawDegree="-131.80"
   drone-dji:FlightPitchDegree="-3.40"
   drone-dji:DewarpFlag="0"
   drone-dji:DewarpData="2022-06-08;3678.87,3671.85,9.16,-21.40,-0.1134,0.0142,0.0002,-0.0003,-0.0012">
   <drone-dji:CalibratedFocalLength>3666.67</drone-dji:CalibratedFocalLength>
   <drone-dji:GimbalYawDegree>-132.3</drone-dji:GimbalYawDegree>
  </rdf:Description>
 </rdf:RDF>
</x:xmpmeta>
<?xpacket end="w"?>"#;

fn photo_seeds() -> Seeds {
    let exif_app1 = |be, o, lat, lon| [b"Exif\0\0".as_slice(), &exif(be, o, lat, lon)].concat();
    let xmp_app1 = [b"http://ns.adobe.com/xap/1.0/\0".as_slice(), DJI_XMP.as_bytes()].concat();
    let base = jpeg(&small_rgb(32, 24), 75);
    let itxt = [b"XML:com.adobe.xmp\0\0\0\0\0".as_slice(), DJI_XMP.as_bytes()].concat();
    let small_png = png(image::DynamicImage::ImageRgb8(small_rgb(16, 12)));
    let rgba16 = image::ImageBuffer::<image::Rgba<u16>, _>::from_fn(8, 6, |x, y| {
        image::Rgba([(x * 8000) as u16, (y * 9000) as u16, 300, if x == 0 { 0 } else { 65535 }])
    });
    let gray = image::GrayImage::from_fn(9, 7, |x, y| image::Luma([(x * 20 + y) as u8]));
    // A progressive (SOF2) frame header with a scan header and no real data.
    let mut sof2 =
        b"\xff\xd8\xff\xc2\x00\x11\x08\x00\x10\x00\x10\x03\x01\x22\x00\x02\x11\x01\x03\x11\x01"
            .to_vec();
    sof2.extend_from_slice(b"\xff\xda\x00\x0c\x03\x01\x00\x02\x11\x03\x11\x00\x3f\x00\xff\xd9");
    vec![
        (
            "jpeg_exif_gps_dji_xmp.jpg",
            jpeg_with(&base, &[exif_app1(false, 1, "N", "W"), xmp_app1.clone()]),
        ),
        (
            "jpeg_exif_be_orientation6.jpg",
            jpeg_with(&jpeg(&small_rgb(12, 20), 60), &[exif_app1(true, 6, "S", "E")]),
        ),
        ("jpeg_gray.jpg", {
            let mut out = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 70)
                .encode_image(&gray)
                .unwrap();
            out
        }),
        ("jpeg_sof2_header.jpg", sof2),
        (
            "png_exif_xmp.png",
            png_with(
                &small_png,
                &[png_chunk(b"eXIf", &exif(false, 3, "N", "E")), png_chunk(b"iTXt", &itxt)],
            ),
        ),
        ("png_rgba16.png", png(image::DynamicImage::ImageRgba16(rgba16))),
        (
            "png_gray_orientation8.png",
            png_with(
                &png(image::DynamicImage::ImageLuma8(gray)),
                &[png_chunk(b"eXIf", &exif(true, 8, "S", "W"))],
            ),
        ),
        ("xmp_packet.xml", DJI_XMP.as_bytes().to_vec()),
    ]
}

// ---------------------------------------------------------------- bundle --

fn bundle_seeds() -> Seeds {
    let model = ModelIdentity {
        sha256: "ab".repeat(32),
        name: "fuzz-model".into(),
        input_size: (64, 64),
        descriptor_dim: 4,
        global_dim: 3,
    };
    let utm = Crs::from_epsg(32615).unwrap();
    let tile = |i: u32, region: &str, crs: Crs, x: f64, y: f64, s: f64, n: usize| {
        let georef = TileGeoref::new(
            format!("{region}/t@{i}"),
            32,
            24,
            GeoTransform::new(crs, x, y, s, s).unwrap(),
        )
        .unwrap();
        let descriptors: Vec<f32> =
            (0..n * 4).map(|k| if k % 4 == (k / 4) % 4 { 1.0 } else { 0.0 }).collect();
        TileInput {
            region: region.into(),
            georef,
            network_gsd_m: 0.7,
            global: vec![0.6, 0.0, 0.8],
            keypoints: (0..n).map(|k| [k as f64 * 1.5, 20.0 - k as f64]).collect(),
            scores: (0..n).map(|k| 1.0 - k as f32 * 0.1).collect(),
            descriptors,
            image: png(image::DynamicImage::ImageRgb8(small_rgb(4, 3))),
            image_mime: "image/png".into(),
        }
    };
    let mut tiling = TilingInfo::new(12.0, 0.25, 8);
    let two = write_bundle(
        &model,
        &tiling,
        &[
            tile(0, "north", utm, 576667.0, 5188223.0, 0.5, 3),
            tile(1, "south", Crs::Wgs84, -0.1, 51.5, 1e-5, 0),
        ],
    )
    .unwrap();
    tiling.region_sides_m.insert("north".into(), vec![12.0, 24.0]);
    let multi =
        write_bundle(&model, &tiling, &[tile(2, "north", Crs::LocalMetric, -50.0, 60.0, 0.2, 5)])
            .unwrap();
    let empty = write_bundle(&model, &TilingInfo::new(10.0, 0.0, 0), &[]).unwrap();
    // The fuzz target seals its input itself: the seeds are bodies, without the SHA-256.
    let body = |b: Vec<u8>| b[..b.len() - 32].to_vec();
    vec![
        ("two_tiles.body", body(two)),
        ("multiscale.body", body(multi)),
        ("empty.body", body(empty)),
    ]
}

// ---------------------------------------------------------------- text ----

fn text(seeds: &[(&'static str, &str)]) -> Seeds {
    seeds.iter().map(|(n, t)| (*n, t.as_bytes().to_vec())).collect()
}

fn world_file_seeds() -> Seeds {
    text(&[
        ("utm.pgw_prj", "0.5\n0.0\n0.0\n-0.5\n576667.25\n5188222.75\n\0EPSG:32615\n"),
        ("wgs84.jgw_prj", "0.00001\n0\n0\n-0.00001\n-0.099995\n51.499995\n\0GEOGCS[\"WGS 84\",DATUM[\"WGS_1984\",SPHEROID[\"WGS 84\",6378137,298.257223563,AUTHORITY[\"EPSG\",\"7030\"]],AUTHORITY[\"EPSG\",\"6326\"]],PRIMEM[\"Greenwich\",0],UNIT[\"degree\",0.0174532925199433],AUTHORITY[\"EPSG\",\"4326\"]]"),
        ("webmerc_crlf.tfw_prj", "  0.3\r\n 0.0\r\n 0.0\r\n -0.3\r\n 1000.15\r\n 6699999.85\r\n\0PROJCRS[\"WGS 84 / Pseudo-Mercator\",BASEGEOGCRS[\"WGS 84\",ID[\"EPSG\",4326]],ID[\"EPSG\",3857]]"),
        ("utm_wkt1.wld_prj", "1e0\n0\n0\n-1e0\n500000.5\n4649999.5\n\0PROJCS[\"WGS 84 / UTM zone 33S\",GEOGCS[\"WGS 84\",AUTHORITY[\"EPSG\",\"4326\"]],PROJECTION[\"Transverse_Mercator\"],UNIT[\"metre\",1],AUTHORITY[\"EPSG\",\"32733\"]]"),
        ("local.wld_prj", "0.18\n0\n0\n-0.18\n-92.71\n92.71\n\0LOCAL\nEPSG:32615 (WGS 84 / UTM zone 15N)\n"),
        ("rotated.wld", "0.5\n0.01\n0.01\n-0.5\n576667.25\n5188222.75\n"),
    ])
}

fn sidecar_seeds() -> Seeds {
    text(&[
        (
            "skyloc_utm.json",
            r#"{"crs": "EPSG:32615", "origin_x": 576667.262871, "origin_y": 5188223.1477, "pixel_width": 0.500329, "pixel_height": 0.500136, "width": 212, "height": 212}"#,
        ),
        (
            "skyloc_wgs84_nosize.json",
            r#"{"crs":"epsg:4326","origin_x":-0.1,"origin_y":51.5,"pixel_width":1e-5,"pixel_height":1e-5}"#,
        ),
        (
            "skyloc_local_null_size.json",
            r#"{"crs": "LOCAL", "origin_x": -92.8, "origin_y": 92.8, "pixel_width": 0.18, "pixel_height": 0.18, "width": null, "height": null}"#,
        ),
        (
            "brighton.json",
            r#"{
  "crs": "EPSG:32630 (WGS 84 / UTM zone 30N)",
  "pixel_size_x_m": 0.25,
  "pixel_size_y_m": 0.25,
  "top_left_corner_of_top_left_pixel_easting": 699650.0,
  "top_left_corner_of_top_left_pixel_northing": 5636010.0,
  "width_px": 4000,
  "height_px": 3000,
  "source": "synthetic"
}"#,
        ),
        (
            "webmerc.json",
            r#"{"crs":"EPSG:3857","origin_x":1000.0,"origin_y":6700000.0,"pixel_width":0.3,"pixel_height":0.3,"width":1,"height":4294967295}"#,
        ),
    ])
}

fn map_index_seeds() -> Seeds {
    text(&[
        ("map.csv", "Filename,Top_left_lat,Top_left_lon,Bottom_right_lat,Bottom_right_long\n\
            tile_0.png,60.40,22.40,60.30,22.50\n\
            tile_1.png,60.40,22.50,60.30,22.60\n\
            absent.png,60.30,22.40,60.20,22.50\n"),
        ("map_available_sizes.csv", "\u{feff}\"file name\", \"top left lat\", \"top left lng\", \"bottom right lat\", \"bottom right lng\", width_px, height_px\r\n\
            \"a, quoted \"\"name\"\".png\",55.5441183336449,38.24398659277347,55.540385063661006,38.25085304785159,1280,1230\r\n\
            b.png,-33.9,151.1,-34.0,151.3,640,480\r\n"),
        ("map_metadata.txt", "filename top_left_lat top_left_lon bottom_right_lat bottom_right_lon\n\
            0.png 55.5441183336449 38.24398659277347 55.540385063661006 38.25085304785159\n\
            1.png 55.5441183336449 38.25085304785159 55.540385063661006 38.25771950292972\n"),
        ("short_columns.csv", "tile,tl_lat_deg,tl_lon_deg,br_lat_deg,br_lon_deg,width,height\nx.jpg,1,1,0,2,5,4\ny.jpg,0.5,179.9,-0.5,180,3,3\n"),
    ])
}

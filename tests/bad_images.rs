//! Hostile and broken photo input, one concern per test (as image-rs names
//! its tests): each must give the right [`ErrorKind`] and a message naming
//! the cause, never a panic. Corrupt *metadata* is not an error: the photo
//! still reads, the field is `None` and a note says why.
#![cfg(not(target_arch = "wasm32"))]

#[path = "common/data.rs"]
mod data;
#[path = "common/png.rs"]
mod png;
use data::read;
use png::png_chunk;

use skyloc::imagery::photo::{decode_photo, read_metadata, sniff_format, Limits};
use skyloc::rng::SplitMix64;
use skyloc::{Error, ErrorKind};

fn expect_err(
    result: skyloc::Result<impl std::fmt::Debug>,
    kind: ErrorKind,
    words: &[&str],
) -> Error {
    let err = match result {
        Ok(v) => panic!("expected a {kind} error mentioning {words:?}, got Ok({v:?})"),
        Err(e) => e,
    };
    assert_eq!(err.kind(), kind, "wrong kind for: {err}");
    let text = err.to_string();
    for w in words {
        assert!(text.contains(w), "message {text:?} should mention {w:?}");
    }
    err
}

fn decode_err(bytes: &[u8], kind: ErrorKind, words: &[&str]) -> Error {
    expect_err(decode_photo(bytes, &Limits::default()).map(|p| p.image.dimensions()), kind, words)
}

fn ihdr(width: u32, height: u32, bit_depth: u8, colour_type: u8) -> Vec<u8> {
    let mut d = width.to_be_bytes().to_vec();
    d.extend_from_slice(&height.to_be_bytes());
    d.extend_from_slice(&[bit_depth, colour_type, 0, 0, 0]);
    png_chunk(b"IHDR", &d)
}

fn png_file(chunks: &[Vec<u8>]) -> Vec<u8> {
    let mut f = b"\x89PNG\r\n\x1a\n".to_vec();
    for c in chunks {
        f.extend_from_slice(c);
    }
    f.extend_from_slice(&png_chunk(b"IEND", b""));
    f
}

/// A zlib stream of `n` zero bytes using fixed-Huffman deflate: one literal
/// 0, then back-references of length 258 at distance 1 (13 bits per 258
/// bytes), literal zeros for the remainder. Compression about 160:1.
fn zlib_zeros(n: u64) -> Vec<u8> {
    struct Bits {
        out: Vec<u8>,
        acc: u32,
        used: u32,
    }
    impl Bits {
        fn bit(&mut self, b: u32) {
            self.acc |= b << self.used;
            self.used += 1;
            if self.used == 8 {
                self.out.push(self.acc as u8);
                self.acc = 0;
                self.used = 0;
            }
        }
        fn code_msb_first(&mut self, code: u32, len: u32) {
            for i in (0..len).rev() {
                self.bit((code >> i) & 1);
            }
        }
    }
    let mut w = Bits { out: vec![0x78, 0x01], acc: 0, used: 0 };
    w.bit(1);
    w.bit(1);
    w.bit(0);
    let literal_zero = |w: &mut Bits| w.code_msb_first(0x30, 8);
    if n > 0 {
        literal_zero(&mut w);
        let rest = n - 1;
        for _ in 0..rest / 258 {
            w.code_msb_first(0xC5, 8);
            w.code_msb_first(0, 5);
        }
        for _ in 0..rest % 258 {
            literal_zero(&mut w);
        }
    }
    w.code_msb_first(0, 7);
    if w.used > 0 {
        w.out.push(w.acc as u8);
    }
    let adler = (((n % 65_521) as u32) << 16) | 1;
    w.out.extend_from_slice(&adler.to_be_bytes());
    w.out
}

/// A PNG whose pixels are all zero, built without materialising them.
fn zero_png(width: u32, height: u32, bit_depth: u8, colour_type: u8) -> Vec<u8> {
    let channels: u64 = match colour_type {
        0 => 1,
        2 => 3,
        4 => 2,
        6 => 4,
        _ => unreachable!(),
    };
    let row = 1 + u64::from(width) * channels * u64::from(bit_depth) / 8;
    let idat = zlib_zeros(row * u64::from(height));
    png_file(&[ihdr(width, height, bit_depth, colour_type), png_chunk(b"IDAT", &idat)])
}

/// A minimal JPEG header: SOI, SOF0 with the given size and 3 components,
/// an SOS header and EOI (no real scan data).
fn jpeg_header(width: u16, height: u16) -> Vec<u8> {
    let mut j = b"\xff\xd8\xff\xc0\x00\x11\x08".to_vec();
    j.extend_from_slice(&height.to_be_bytes());
    j.extend_from_slice(&width.to_be_bytes());
    j.extend_from_slice(b"\x03\x01\x22\x00\x02\x11\x01\x03\x11\x01");
    j.extend_from_slice(b"\xff\xda\x00\x0c\x03\x01\x00\x02\x11\x03\x11\x00\x3f\x00\xff\xd9");
    j
}

fn small_jpeg() -> Vec<u8> {
    let img =
        image::RgbImage::from_fn(64, 48, |x, y| image::Rgb([(x * 4) as u8, (y * 5) as u8, 90]));
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90).encode_image(&img).unwrap();
    jpeg
}

fn small_png() -> Vec<u8> {
    let img =
        image::RgbImage::from_fn(40, 30, |x, y| image::Rgb([(x * 6) as u8, (y * 8) as u8, 17]));
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
    png
}

fn splice_jpeg_exif(jpeg: &[u8], tiff: &[u8]) -> Vec<u8> {
    let mut out = jpeg[..2].to_vec();
    out.extend_from_slice(b"\xff\xe1");
    out.extend_from_slice(&u16::try_from(2 + 6 + tiff.len()).unwrap().to_be_bytes());
    out.extend_from_slice(b"Exif\0\0");
    out.extend_from_slice(tiff);
    out.extend_from_slice(&jpeg[2..]);
    out
}

/// One TIFF IFD entry: tag, type (2 ASCII, 3 SHORT, 5 RATIONAL, 1 BYTE,
/// 4 LONG), count, value bytes (big-endian).
type Entry = (u16, u16, u32, Vec<u8>);

fn rationals(values: &[(u32, u32)]) -> Vec<u8> {
    values.iter().flat_map(|&(n, d)| [n.to_be_bytes(), d.to_be_bytes()].concat()).collect()
}

/// A big-endian TIFF block: IFD0 with `ifd0` entries plus a GPS IFD pointer
/// when `gps` is non-empty, then the GPS IFD. Entries must be sorted by tag.
fn tiff(ifd0: &[Entry], gps: &[Entry]) -> Vec<u8> {
    let ifd_len = |n: usize| 2 + 12 * n + 4;
    let n0 = ifd0.len() + usize::from(!gps.is_empty());
    let gps_at = 8 + ifd_len(n0);
    let mut data_at = gps_at + if gps.is_empty() { 0 } else { ifd_len(gps.len()) };
    let mut data = Vec::new();
    let mut write_ifd = |out: &mut Vec<u8>, entries: &[Entry], extra: Option<Entry>| {
        let mut all: Vec<Entry> = entries.to_vec();
        all.extend(extra);
        all.sort_by_key(|e| e.0);
        out.extend_from_slice(&u16::try_from(all.len()).unwrap().to_be_bytes());
        for (tag, ty, count, value) in &all {
            out.extend_from_slice(&tag.to_be_bytes());
            out.extend_from_slice(&ty.to_be_bytes());
            out.extend_from_slice(&count.to_be_bytes());
            if value.len() <= 4 {
                let mut v = value.clone();
                v.resize(4, 0);
                out.extend_from_slice(&v);
            } else {
                out.extend_from_slice(&u32::try_from(data_at).unwrap().to_be_bytes());
                data.extend_from_slice(value);
                data_at += value.len();
            }
        }
        out.extend_from_slice(&0u32.to_be_bytes());
    };
    let mut out = b"MM\0\x2a\0\0\0\x08".to_vec();
    let pointer = (!gps.is_empty())
        .then(|| (0x8825, 4, 1, u32::try_from(gps_at).unwrap().to_be_bytes().to_vec()));
    write_ifd(&mut out, ifd0, pointer);
    if !gps.is_empty() {
        write_ifd(&mut out, gps, None);
    }
    out.extend_from_slice(&data);
    out
}

fn gps_entries(
    lat: &[(u32, u32)],
    lat_ref: &[u8],
    lon: &[(u32, u32)],
    lon_ref: &[u8],
) -> Vec<Entry> {
    vec![
        (1, 2, 2, [lat_ref, b"\0"].concat()),
        (2, 5, u32::try_from(lat.len()).unwrap(), rationals(lat)),
        (3, 2, 2, [lon_ref, b"\0"].concat()),
        (4, 5, u32::try_from(lon.len()).unwrap(), rationals(lon)),
        (5, 1, 1, vec![1]),
        (6, 5, 1, rationals(&[(125, 10)])),
    ]
}

#[test]
fn empty_input_is_not_an_image() {
    decode_err(b"", ErrorKind::BadInput, &["not a JPEG or PNG image", "empty"]);
    expect_err(read_metadata(b"", &Limits::default()), ErrorKind::BadInput, &["empty"]);
}

#[test]
fn random_bytes_are_not_an_image() {
    let mut rng = SplitMix64::new(7);
    let bytes: Vec<u8> = (0..4096).map(|_| rng.next_u64() as u8).collect();
    let bytes = [&[0x00u8, 0x01][..], &bytes].concat();
    decode_err(
        &bytes,
        ErrorKind::BadInput,
        &["not a JPEG or PNG image", "unrecognised binary data (4098 bytes"],
    );
}

#[test]
fn an_unknown_file_is_described_without_its_bytes() {
    let err = decode_err(b"\x00\x13\x37\xc0\xff\xee\x42", ErrorKind::BadInput, &["binary data"]);
    assert!(!err.to_string().contains("13 37"), "the bytes are echoed: {err}");
}

#[test]
fn text_file_is_named_as_text() {
    let csv = b"filename,latitude,longitude\nDJI_0018.JPG,46.84,-91.99\n";
    decode_err(csv, ErrorKind::BadInput, &["not a JPEG or PNG image", "looks like text"]);
    expect_err(sniff_format(b"{\"json\": true}"), ErrorKind::BadInput, &["looks like text"]);
}

#[test]
fn other_image_formats_are_named() {
    decode_err(b"GIF89a\x01\x00\x01\x00", ErrorKind::BadInput, &["GIF"]);
    decode_err(b"II*\0\x08\0\0\0", ErrorKind::BadInput, &["TIFF"]);
}

#[test]
fn truncated_brighton_jpeg_is_refused() {
    let full = read("brighton-beach/images/DJI_0018.JPG");
    for percent in [10usize, 50, 90] {
        let cut = &full[..full.len() * percent / 100];
        let err = decode_err(cut, ErrorKind::BadInput, &["JPEG image data", "truncated"]);
        println!("{percent} %: {err}");
        let meta = read_metadata(cut, &Limits::default()).unwrap();
        assert!(meta.gps.is_some() && meta.dji.is_some(), "header metadata survives truncation");
    }
}

#[test]
fn truncated_header_is_refused() {
    let full = read("brighton-beach/images/DJI_0018.JPG");
    let err = expect_err(
        read_metadata(&full[..30_000], &Limits::default()),
        ErrorKind::BadInput,
        &["JPEG header", "truncated"],
    );
    println!("{err}");
}

#[test]
fn jpeg_truncated_anywhere_is_refused() {
    let jpeg = small_jpeg();
    assert!(decode_photo(&jpeg, &Limits::default()).is_ok());
    for len in 0..jpeg.len() {
        let err = decode_photo(&jpeg[..len], &Limits::default()).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::BadInput, "length {len}: {err}");
    }
}

#[test]
fn corrupt_jpeg_scan_data_is_called_corrupt_not_truncated() {
    let jpeg = small_jpeg();
    let sos = jpeg.windows(2).position(|w| w == [0xFF, 0xDA]).unwrap();
    let scan = sos + 2 + usize::from(u16::from_be_bytes([jpeg[sos + 2], jpeg[sos + 3]]));
    let mut bad = jpeg.clone();
    // A reserved marker code inside the entropy-coded data: the file is whole but invalid.
    bad[scan + 10] = 0xFF;
    bad[scan + 11] = 0x42;
    let err = decode_err(&bad, ErrorKind::BadInput, &["JPEG image data", "corrupt"]);
    assert!(!err.to_string().contains("truncated"), "{err}");
    // The same photo cut short is truncated.
    decode_err(&jpeg[..scan + 40], ErrorKind::BadInput, &["JPEG image data", "truncated"]);
}

#[test]
fn png_truncated_anywhere_is_refused() {
    let png = small_png();
    assert!(decode_photo(&png, &Limits::default()).is_ok());
    for len in 0..png.len() - 12 {
        let err = decode_photo(&png[..len], &Limits::default()).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::BadInput, "length {len}: {err}");
    }
    let tile = read("aero-vloc-sample/map/0.png");
    let err = decode_err(&tile[..tile.len() / 2], ErrorKind::BadInput, &["PNG image data"]);
    println!("half a PNG tile: {err}");
}

#[test]
fn png_with_corrupt_crc_is_refused() {
    let mut png = small_png();
    let idat = png.windows(4).position(|w| w == b"IDAT").unwrap();
    let len = u32::from_be_bytes(png[idat - 4..idat].try_into().unwrap()) as usize;
    png[idat + 4 + len] ^= 0xFF;
    let err = decode_err(&png, ErrorKind::BadInput, &["PNG image data", "CRC"]);
    println!("{err}");
}

#[test]
fn png_with_corrupt_deflate_data_is_refused() {
    let good = small_png();
    let idat = good.windows(4).position(|w| w == b"IDAT").unwrap();
    let len = u32::from_be_bytes(good[idat - 4..idat].try_into().unwrap()) as usize;
    let mut data = good[idat + 4..idat + 4 + len].to_vec();
    data[3] ^= 0xFF;
    let mut png = good[..idat - 4].to_vec();
    png.extend_from_slice(&png_chunk(b"IDAT", &data));
    png.extend_from_slice(&good[idat + 4 + len + 4..]);
    let err = decode_err(&png, ErrorKind::BadInput, &["PNG image data", "deflate"]);
    println!("{err}");
}

#[test]
fn png_ihdr_claiming_100k_by_100k_is_refused_before_decoding() {
    let png = png_file(&[ihdr(100_000, 100_000, 8, 2), png_chunk(b"IDAT", &zlib_zeros(10))]);
    let err = decode_err(&png, ErrorKind::Limits, &["photo width", "100000", "16384"]);
    assert_eq!(err, Error::limit("photo width", 16_384, 100_000));
    expect_err(read_metadata(&png, &Limits::default()), ErrorKind::Limits, &["photo width"]);
}

#[test]
fn zero_bomb_encoder_is_a_valid_png() {
    let png = zero_png(2000, 1500, 8, 0);
    assert!(png.len() < 40_000, "{} bytes", png.len());
    let photo = decode_photo(&png, &Limits::default()).unwrap();
    assert_eq!(photo.image.dimensions(), (2000, 1500));
    assert!(photo.image.as_raw().iter().all(|&b| b == 0));
}

#[test]
fn png_bomb_over_pixel_limit_is_refused_before_inflating() {
    let png = zero_png(12_000, 12_000, 8, 0);
    println!("12000 x 12000 zero PNG: {} bytes compressed, 144 MB decoded", png.len());
    assert!(png.len() < 1_000_000);
    let err = decode_err(&png, ErrorKind::Limits, &["photo pixels"]);
    assert_eq!(err, Error::limit("photo pixels", 60_000_000, 144_000_000));
    let png = zero_png(20_000, 20_000, 8, 0);
    println!("20000 x 20000 zero PNG: {} bytes compressed, 400 MB decoded", png.len());
    assert!(png.len() < 3_000_000);
    decode_err(&png, ErrorKind::Limits, &["photo width", "20000"]);
}

#[test]
fn png_bomb_over_allocation_limit_is_refused_before_inflating() {
    let png = zero_png(7_500, 7_500, 16, 6);
    let err = decode_err(&png, ErrorKind::Limits, &["photo decoder allocation"]);
    let want = 7_500u64 * 7_500 * (8 + 3);
    assert_eq!(err, Error::limit("photo decoder allocation", 512 * 1024 * 1024, want));
}

#[test]
fn jpeg_sof_claiming_65000_by_65000_is_refused() {
    let err =
        decode_err(&jpeg_header(65_000, 65_000), ErrorKind::Limits, &["photo width", "65000"]);
    assert_eq!(err, Error::limit("photo width", 16_384, 65_000));
}

#[test]
fn hundred_megapixel_header_is_refused() {
    let want = Error::limit("photo pixels", 60_000_000, 12_000 * 8_334);
    let err = decode_err(&jpeg_header(12_000, 8_334), ErrorKind::Limits, &["photo pixels"]);
    assert_eq!(err, want);
    let png = png_file(&[ihdr(12_000, 8_334, 8, 2), png_chunk(b"IDAT", &zlib_zeros(10))]);
    assert_eq!(read_metadata(&png, &Limits::default()).unwrap_err(), want);
}

#[test]
fn current_48_megapixel_drone_header_passes() {
    let meta = read_metadata(&jpeg_header(8064, 6048), &Limits::default()).unwrap();
    assert_eq!((meta.width, meta.height), (8064, 6048));
}

#[test]
fn file_over_byte_limit_is_refused() {
    let limits = Limits { max_bytes: 1000, ..Limits::default() };
    let jpeg = small_jpeg();
    let err =
        expect_err(decode_photo(&jpeg, &limits).map(|_| ()), ErrorKind::Limits, &["photo bytes"]);
    assert_eq!(err, Error::limit("photo bytes", 1000, jpeg.len() as u64));
}

#[test]
fn arithmetic_coded_jpeg_is_unsupported() {
    let mut jpeg = small_jpeg();
    let sof = jpeg.windows(2).position(|w| w == b"\xff\xc0").unwrap();
    jpeg[sof + 1] = 0xCA;
    decode_err(&jpeg, ErrorKind::Unsupported, &["progressive arithmetic"]);
    assert!(read_metadata(&jpeg, &Limits::default()).is_ok(), "metadata does not need the pixels");
}

#[test]
fn corrupt_exif_offsets_are_notes_not_errors() {
    let mut photo = read("brighton-beach/images/DJI_0024.JPG");
    let tiff_at = photo.windows(6).position(|w| w == b"Exif\0\0").unwrap() + 6;
    assert_eq!(&photo[tiff_at..tiff_at + 4], b"MM\0*");
    photo[tiff_at + 4..tiff_at + 8].copy_from_slice(&0x7FFF_FFF0u32.to_be_bytes());
    let meta = read_metadata(&photo, &Limits::default()).unwrap();
    println!("notes: {:?}", meta.notes);
    assert_eq!((meta.gps, meta.model, meta.orientation), (None, None, 1));
    assert!(meta.dji.is_some(), "the XMP is independent of the EXIF");
    assert!(meta.notes.iter().any(|n| n.contains("EXIF")), "{:?}", meta.notes);

    let mut gps =
        gps_entries(&[(46, 1), (50, 1), (3375, 100)], b"N", &[(91, 1), (59, 1), (0, 1)], b"W");
    gps[1].3[4..8].copy_from_slice(&1u32.to_be_bytes());
    let mut block = tiff(&[], &gps);
    let gps_ifd = u32::from_be_bytes(block[18..22].try_into().unwrap());
    assert_eq!(gps_ifd, 26);
    block[18..22].copy_from_slice(&0xFFFF_FF00u32.to_be_bytes());
    let bytes = splice_jpeg_exif(&small_jpeg(), &block);
    let photo = decode_photo(&bytes, &Limits::default()).unwrap();
    println!("notes: {:?}", photo.metadata.notes);
    assert_eq!(photo.metadata.gps, None);
    assert!(photo.metadata.notes.iter().any(|n| n.contains("EXIF")));
}

#[test]
fn garbage_exif_block_is_a_note() {
    let bytes = splice_jpeg_exif(&small_jpeg(), b"this is not a TIFF header");
    let photo = decode_photo(&bytes, &Limits::default()).unwrap();
    assert_eq!(photo.image.dimensions(), (64, 48));
    assert!(
        photo.metadata.notes.iter().any(|n| n.contains("EXIF unreadable")),
        "{:?}",
        photo.metadata.notes
    );
}

#[test]
fn gps_absent_is_none() {
    let orientation_only = tiff(&[(0x0112, 3, 1, 1u16.to_be_bytes().to_vec())], &[]);
    let meta =
        read_metadata(&splice_jpeg_exif(&small_jpeg(), &orientation_only), &Limits::default())
            .unwrap();
    assert_eq!(meta.gps, None);
    assert!(meta.notes.is_empty(), "{:?}", meta.notes);
    let meta = read_metadata(&small_jpeg(), &Limits::default()).unwrap();
    assert_eq!((meta.gps, meta.dji), (None, None));
}

#[test]
fn synthetic_gps_reads_signs_and_altitude() {
    let gps =
        gps_entries(&[(10, 1), (30, 1), (36, 1)], b"S", &[(120, 1), (15, 1), (900, 100)], b"W");
    let meta =
        read_metadata(&splice_jpeg_exif(&small_jpeg(), &tiff(&[], &gps)), &Limits::default())
            .unwrap();
    let fix = meta.gps.unwrap();
    assert!((fix.lat_deg + (10.0 + 30.0 / 60.0 + 36.0 / 3600.0)).abs() < 1e-12);
    assert!((fix.lon_deg + (120.0 + 15.0 / 60.0 + 9.0 / 3600.0)).abs() < 1e-12);
    assert_eq!(fix.altitude_m, Some(-12.5), "GPSAltitudeRef 1 = below sea level");
}

#[test]
fn gps_zero_denominator_is_none_with_note() {
    let gps = gps_entries(&[(46, 0), (50, 1), (0, 1)], b"N", &[(91, 1), (59, 1), (0, 1)], b"W");
    let meta =
        read_metadata(&splice_jpeg_exif(&small_jpeg(), &tiff(&[], &gps)), &Limits::default())
            .unwrap();
    assert_eq!(meta.gps, None);
    assert!(meta.notes.iter().any(|n| n.contains("zero denominator")), "{:?}", meta.notes);
}

#[test]
fn gps_out_of_range_is_none_with_note() {
    let gps = gps_entries(&[(95, 1), (0, 1), (0, 1)], b"N", &[(91, 1), (59, 1), (0, 1)], b"W");
    let meta =
        read_metadata(&splice_jpeg_exif(&small_jpeg(), &tiff(&[], &gps)), &Limits::default())
            .unwrap();
    assert_eq!(meta.gps, None);
    assert!(meta.notes.iter().any(|n| n.contains("more than 90")), "{:?}", meta.notes);
    let gps = gps_entries(&[(46, 1), (0, 1), (0, 1)], b"N", &[(181, 1), (0, 1), (0, 1)], b"E");
    let meta =
        read_metadata(&splice_jpeg_exif(&small_jpeg(), &tiff(&[], &gps)), &Limits::default())
            .unwrap();
    assert_eq!(meta.gps, None);
}

#[test]
fn gps_as_one_fractional_rational_is_read_as_decimal_degrees_with_a_note() {
    let gps = gps_entries(&[(4_684_286, 100_000)], b"N", &[(9_199_417, 100_000)], b"W");
    let meta =
        read_metadata(&splice_jpeg_exif(&small_jpeg(), &tiff(&[], &gps)), &Limits::default())
            .unwrap();
    let fix = meta.gps.unwrap();
    assert!((fix.lat_deg - 46.84286).abs() < 1e-12 && (fix.lon_deg + 91.99417).abs() < 1e-12);
    for tag in ["GPSLatitude", "GPSLongitude"] {
        assert!(
            meta.notes.iter().any(|n| n.contains(tag) && n.contains("read as decimal degrees")),
            "{:?}",
            meta.notes
        );
    }
}

#[test]
fn gps_as_whole_degrees_alone_is_ignored_with_a_note() {
    let gps = gps_entries(&[(46, 1)], b"N", &[(91, 1), (59, 1), (0, 1)], b"W");
    let meta =
        read_metadata(&splice_jpeg_exif(&small_jpeg(), &tiff(&[], &gps)), &Limits::default())
            .unwrap();
    assert_eq!(meta.gps, None);
    assert!(
        meta.notes.iter().any(|n| n.contains("GPSLatitude") && n.contains("whole degrees")),
        "{:?}",
        meta.notes
    );
}

#[test]
fn invalid_orientation_is_treated_as_upright() {
    let block = tiff(&[(0x0112, 3, 1, 9u16.to_be_bytes().to_vec())], &[]);
    let photo = decode_photo(&splice_jpeg_exif(&small_jpeg(), &block), &Limits::default()).unwrap();
    assert_eq!((photo.metadata.orientation, photo.image.dimensions()), (1, (64, 48)));
    assert!(photo.metadata.notes.iter().any(|n| n.contains("Orientation 9")));
}

#[test]
fn random_bytes_after_valid_signatures_never_panic() {
    let mut rng = SplitMix64::new(2024);
    for round in 0..400 {
        let prefix: &[u8] = if round % 2 == 0 { b"\xff\xd8\xff" } else { b"\x89PNG\r\n\x1a\n" };
        let len = rng.below(300);
        let tail: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        let bytes = [prefix, &tail].concat();
        if let Err(e) = decode_photo(&bytes, &Limits::default()) {
            assert_ne!(e.kind(), ErrorKind::Internal, "round {round}: {e}");
        }
    }
}

#[test]
fn mutated_small_images_never_panic() {
    let mut rng = SplitMix64::new(99);
    for (name, original) in [("jpeg", small_jpeg()), ("png", small_png())] {
        for round in 0..300 {
            let mut bytes = original.clone();
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(bytes.len());
                bytes[at] = rng.next_u64() as u8;
            }
            match decode_photo(&bytes, &Limits::default()) {
                Ok(p) => assert_eq!(
                    (p.image.width() * p.image.height() * 3) as usize,
                    p.image.as_raw().len()
                ),
                Err(e) => assert_ne!(e.kind(), ErrorKind::Internal, "{name} round {round}: {e}"),
            }
        }
    }
}

//! The hostile-input table (`tests/hostile/cases.json`): photos, bundles,
//! reference folders and CLI arguments that must each end in a clear error
//! of the right kind, `not_localized`, or an honest fix — never a panic, an
//! internal error or a hang. Every case's input is made at test time, in a
//! temporary folder, by the generator its `input.make` names (below); the
//! built `skyloc` runs each case under a timeout.
//!
//! `cargo test --test hostile -- --nocapture` prints one line per case.
//! `SKYLOC_HOSTILE_ONLY=id,id` runs only those cases;
//! `SKYLOC_HOSTILE_MARKDOWN=docs/hostile-inputs.md` also writes the table
//! with this run's results as Markdown.
//! `SKYLOC_HOSTILE_EXPORT=DIR` also keeps, in `DIR`, the input of every photo
//! and bundle case that is a file, the shared bundle and a `manifest.json`
//! of them, for the page's run of the same cases (`tests/e2e/hostile.mjs`).

#[path = "common/data.rs"]
mod data;
#[path = "common/png.rs"]
mod png;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use skyloc::geo::projection::LatLon;

/// Wall-clock limit of one case unless it sets `max_seconds`.
const CASE_TIMEOUT_S: u64 = 120;

fn manifest() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn model() -> PathBuf {
    manifest().join("models/skyloc.onnx")
}

fn brighton(rel: &str) -> PathBuf {
    data::data_dir().join("brighton-beach").join(rel)
}

/// A base photo by its stem (`DJI_0021`).
fn base_photo(stem: &str) -> PathBuf {
    brighton(&format!("images/{stem}.JPG"))
}

/// What one run of the CLI did.
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    seconds: f64,
    timed_out: bool,
}

fn run_cli(args: &[String], timeout: Duration) -> Run {
    let start = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_skyloc"))
        .args(args)
        .current_dir(manifest())
        .env("SKYLOC_MODEL", model())
        .env_remove("SKYLOC_BUNDLE")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn skyloc");
    let mut out = child.stdout.take().expect("stdout");
    let mut err = child.stderr.take().expect("stderr");
    let out_t = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = out.read_to_end(&mut s);
        s
    });
    let err_t = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = err.read_to_end(&mut s);
        s
    });
    let mut timed_out = false;
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if start.elapsed() > timeout {
            timed_out = true;
            let _ = child.kill();
            break child.wait().expect("wait after kill");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let lossy = |v: Vec<u8>| String::from_utf8_lossy(&v).into_owned();
    Run {
        code: status.code(),
        stdout: lossy(out_t.join().unwrap_or_default()),
        stderr: lossy(err_t.join().unwrap_or_default()),
        seconds: start.elapsed().as_secs_f64(),
        timed_out,
    }
}

/// The Brighton-only bundle every photo case locates against, built once.
fn shared_bundle(tmp: &Path) -> PathBuf {
    let out = tmp.join("brighton.skyloc");
    let args: Vec<String> = [
        "bundle",
        brighton("reference").to_str().expect("utf-8 path"),
        "--tile-side-m",
        "40",
        "--max-keypoints",
        "512",
        "--out",
        out.to_str().expect("utf-8 path"),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let r = run_cli(&args, Duration::from_secs(600));
    assert_eq!(r.code, Some(0), "shared bundle failed: {}{}", r.stdout, r.stderr);
    out
}

// ---------------------------------------------------------------- generators

fn p_str<'a>(input: &'a Value, key: &str) -> &'a str {
    input[key].as_str().unwrap_or_else(|| panic!("input.{key}: a string, in {input}"))
}

fn p_f64(input: &Value, key: &str) -> f64 {
    input[key].as_f64().unwrap_or_else(|| panic!("input.{key}: a number, in {input}"))
}

fn p_u32(input: &Value, key: &str) -> u32 {
    u32::try_from(input[key].as_u64().unwrap_or_else(|| panic!("input.{key}: an integer")))
        .expect("u32")
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn write(path: &Path, bytes: &[u8]) -> PathBuf {
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    path.to_path_buf()
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex")).collect()
}

/// A small deterministic generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn byte(&mut self) -> u8 {
        (self.next() >> 56) as u8
    }
}

fn encode(img: &image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, format).expect("encode");
    buf.into_inner()
}

fn noise_png(width: u32, height: u32, seed: u64) -> Vec<u8> {
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let img = image::RgbImage::from_fn(width, height, |_, _| {
        image::Rgb([rng.byte(), rng.byte(), rng.byte()])
    });
    encode(&image::DynamicImage::ImageRgb8(img), image::ImageFormat::Png)
}

/// Big-endian u16 at `i`.
fn be16(b: &[u8], i: usize) -> usize {
    usize::from(u16::from_be_bytes([b[i], b[i + 1]]))
}

/// `(marker, segment start, total length)` of the JPEG's marker segments before its scan.
fn jpeg_segments(b: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut segs = Vec::new();
    let mut i = 2;
    while i + 4 <= b.len() && b[i] == 0xFF {
        let marker = b[i + 1];
        let len = 2 + be16(b, i + 2);
        segs.push((marker, i, len));
        if marker == 0xDA {
            break;
        }
        i += len;
    }
    segs
}

/// Where the EXIF TIFF block of a JPEG lies.
fn exif_tiff(b: &[u8]) -> usize {
    jpeg_segments(b)
        .into_iter()
        .find(|&(m, s, _)| m == 0xE1 && &b[s + 4..s + 10] == b"Exif\0\0")
        .map(|(_, s, _)| s + 10)
        .expect("an EXIF APP1 segment")
}

/// The offset (in the file) of the 12-byte IFD entry for `tag`, in IFD0 or the EXIF IFD,
/// and whether the TIFF is little-endian.
fn exif_entry(b: &[u8], tag: u16) -> (usize, bool) {
    let t = exif_tiff(b);
    let le = &b[t..t + 2] == b"II";
    let r16 = |i: usize| {
        let v = [b[t + i], b[t + i + 1]];
        usize::from(if le { u16::from_le_bytes(v) } else { u16::from_be_bytes(v) })
    };
    let r32 = |i: usize| {
        let v = [b[t + i], b[t + i + 1], b[t + i + 2], b[t + i + 3]];
        (if le { u32::from_le_bytes(v) } else { u32::from_be_bytes(v) }) as usize
    };
    let mut ifds = vec![r32(4)];
    while let Some(ifd) = ifds.pop() {
        for k in 0..r16(ifd) {
            let e = ifd + 2 + 12 * k;
            let id = r16(e);
            if id == usize::from(tag) {
                return (t + e, le);
            }
            if id == 0x8769 {
                ifds.push(r32(e + 8));
            }
        }
    }
    panic!("EXIF tag {tag:#06x} not found");
}

fn put_u16(b: &mut [u8], at: usize, v: u16, le: bool) {
    b[at..at + 2].copy_from_slice(&if le { v.to_le_bytes() } else { v.to_be_bytes() });
}

fn put_u32(b: &mut [u8], at: usize, v: u32, le: bool) {
    b[at..at + 4].copy_from_slice(&if le { v.to_le_bytes() } else { v.to_be_bytes() });
}

/// Replaces `[start, end)` of a JPEG's marker segment holding it, fixing that segment's length.
fn splice_segment(b: &[u8], start: usize, end: usize, with: &[u8]) -> Vec<u8> {
    let (_, s, _) = jpeg_segments(b)
        .into_iter()
        .find(|&(_, s, len)| s < start && end <= s + len)
        .expect("a segment holding the range");
    let mut out = [&b[..start], with, &b[end..]].concat();
    let len = be16(b, s + 2) + with.len() - (end - start);
    let len = u16::try_from(len).expect("segment stays under 64 KiB");
    out[s + 2..s + 4].copy_from_slice(&len.to_be_bytes());
    out
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Bundle v2 header fields: (index offset, index length).
fn bundle_index(b: &[u8]) -> (usize, usize) {
    let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes")) as usize;
    (u64_at(16), u64_at(24))
}

/// Recomputes the header CRC (bytes 60..64) and, with `index`, the index CRC (32..36).
fn fix_bundle_crcs(b: &mut [u8], index: bool) {
    if index {
        let (off, len) = bundle_index(b);
        let crc = crc32fast::hash(&b[off..off + len]);
        b[32..36].copy_from_slice(&crc.to_le_bytes());
    }
    let crc = crc32fast::hash(&b[..60]);
    b[60..64].copy_from_slice(&crc.to_le_bytes());
}

/// The tile records' features blocks, `(offset, length)`.
fn bundle_feature_blocks(b: &[u8]) -> Vec<(usize, usize)> {
    let (off, _) = bundle_index(b);
    let j = u32::from_le_bytes(b[off..off + 4].try_into().expect("4 bytes")) as usize;
    let json: Value = serde_json::from_slice(&b[off + 4..off + 4 + j]).expect("index JSON");
    let tiles = json["tiles"].as_u64().expect("tiles") as usize;
    let records = off + 4 + j;
    let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes")) as usize;
    (0..tiles).map(|t| (u64_at(records + 128 * t + 80), u64_at(records + 128 * t + 88))).collect()
}

/// Writes one file of a reference folder by its recipe name.
fn ref_file(dir: &Path, recipe: &str) {
    let reference = brighton("reference");
    match recipe {
        "noise.png" => {
            write(&dir.join("noise.png"), &noise_png(256, 256, 11));
        }
        "orthophoto.png" | "orthophoto_georef.json" => {
            write(&dir.join(recipe), &read(&reference.join(recipe)));
        }
        "malformed_sidecar" => {
            let json = read(&reference.join("orthophoto_georef.json"));
            write(&dir.join("orthophoto_georef.json"), &json[..json.len() / 2]);
        }
        "world_zero" => {
            write(&dir.join("noise.pgw"), b"0\n0\n0\n0\n576667.5\n5188223.0\n");
        }
        "geotiff_cut" => {
            let tif = read(&reference.join("orthophoto.tif"));
            write(&dir.join("orthophoto.tif"), &tif[..tif.len() * 2 / 5]);
        }
        "map_csv_nan" => {
            write(
                &dir.join("map.csv"),
                b"Filename,Top_left_lat,Top_left_lon,Bottom_right_lat,Bottom_right_long\nnoise.png,NaN,NaN,NaN,NaN\n",
            );
        }
        "map_csv_long_line" => {
            let mut s = b"Filename,Top_left_lat,Top_left_lon,Bottom_right_lat,Bottom_right_long\nnoise.png,"
                .to_vec();
            s.extend(std::iter::repeat_n(b'7', 1_000_000));
            s.extend_from_slice(b",22.46,60.40,22.47\n");
            write(&dir.join("map.csv"), &s);
        }
        other => panic!("unknown reference file recipe {other:?}"),
    }
}

/// A camera seeing a few ground points, for `skyloc pnp`.
fn pnp_request(params: &Value) -> String {
    let mut points = Vec::new();
    for (i, (x, y)) in [
        (100.0, 100.0),
        (1100.0, 120.0),
        (600.0, 450.0),
        (150.0, 800.0),
        (1050.0, 820.0),
        (400.0, 300.0),
    ]
    .into_iter()
    .enumerate()
    {
        let k = i as f64;
        points.push(
            serde_json::json!({"px": [x, y], "lat": 50.8 + 1e-5 * k, "lon": -0.13 + 2e-5 * k}),
        );
    }
    serde_json::json!({"image_size": [1200, 900], "hfov_deg": 70.0, "points": points, "params": params})
        .to_string()
}

/// Makes a case's input in `dir` and returns the path `{input}` stands for.
fn make_input(input: &Value, dir: &Path, bundle: &Path) -> PathBuf {
    let base = || base_photo(p_str(input, "base"));
    match p_str(input, "make") {
        "none" => dir.to_path_buf(),
        "bytes" => {
            let bytes = match (input["text"].as_str(), input["hex"].as_str()) {
                (Some(t), _) => t.as_bytes().to_vec(),
                (None, Some(h)) => hex(h),
                _ => panic!("bytes: give text or hex"),
            };
            write(&dir.join(p_str(input, "name")), &bytes)
        }
        "path" => {
            let data = data::data_dir();
            PathBuf::from(p_str(input, "path").replace("{data}", data.to_str().expect("utf-8")))
        }
        "copy" => write(&dir.join("photo.jpg"), &read(&base())),
        "truncate" => {
            let b = read(&base());
            let n = (b.len() as f64 * p_f64(input, "fraction")) as usize;
            write(&dir.join("cut.jpg"), &b[..n])
        }
        "jpeg_scan_marker" => {
            let mut b = read(&base());
            let (_, sos, len) = *jpeg_segments(&b).last().expect("segments");
            let at = sos + len + (b.len() - sos - len) / 3;
            b[at] = 0xFF;
            b[at + 1] = 0x42;
            write(&dir.join("scan.jpg"), &b)
        }
        "jpeg_sof_size" => {
            let mut b = read(&base());
            let (_, s, _) = jpeg_segments(&b)
                .into_iter()
                .find(|&(m, _, _)| (0xC0..=0xC3).contains(&m))
                .expect("a SOF segment");
            b[s + 5..s + 7].copy_from_slice(&(p_u32(input, "height") as u16).to_be_bytes());
            b[s + 7..s + 9].copy_from_slice(&(p_u32(input, "width") as u16).to_be_bytes());
            write(&dir.join("sof.jpg"), &b)
        }
        "png_bad_crc" => {
            let mut b = noise_png(64, 64, 5);
            let idat = find(&b, b"IDAT").expect("IDAT");
            let len = u32::from_be_bytes(b[idat - 4..idat].try_into().expect("4")) as usize;
            b[idat + 4 + len] ^= 0x5A;
            write(&dir.join("crc.png"), &b)
        }
        "png_noise" => {
            let b = noise_png(
                p_u32(input, "width"),
                p_u32(input, "height"),
                input["seed"].as_u64().unwrap_or(1),
            );
            let n = (b.len() as f64 * input["cut_fraction"].as_f64().unwrap_or(1.0)) as usize;
            write(&dir.join("noise.png"), &b[..n])
        }
        "png_grey" => {
            let v = p_u32(input, "value") as u8;
            let img = image::GrayImage::from_pixel(
                p_u32(input, "width"),
                p_u32(input, "height"),
                image::Luma([v]),
            );
            write(
                &dir.join("grey.png"),
                &encode(&image::DynamicImage::ImageLuma8(img), image::ImageFormat::Png),
            )
        }
        "png_declared" => {
            let mut ihdr = p_u32(input, "width").to_be_bytes().to_vec();
            ihdr.extend_from_slice(&p_u32(input, "height").to_be_bytes());
            ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
            let idat = [0x78, 0x9C, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01];
            let b = [
                b"\x89PNG\r\n\x1a\n".to_vec(),
                png::png_chunk(b"IHDR", &ihdr),
                png::png_chunk(b"IDAT", &idat),
                png::png_chunk(b"IEND", &[]),
            ]
            .concat();
            write(&dir.join("bomb.png"), &b)
        }
        "jpeg_blocks" => {
            let mut rng = Rng(input["seed"].as_u64().unwrap_or(1) | 1);
            let (w, h) = (p_u32(input, "width"), p_u32(input, "height"));
            let shades: Vec<u8> = (0..(w / 8 + 1) * (h / 8 + 1)).map(|_| rng.byte()).collect();
            let img = image::GrayImage::from_fn(w, h, |x, y| {
                image::Luma([shades[((y / 8) * (w / 8 + 1) + x / 8) as usize]])
            });
            write(
                &dir.join("blocks.jpg"),
                &encode(&image::DynamicImage::ImageLuma8(img), image::ImageFormat::Jpeg),
            )
        }
        "sparse" => {
            use std::io::Write;
            let path = dir.join(p_str(input, "name"));
            let mut f = std::fs::File::create(&path).expect("create");
            f.write_all(&hex(input["hex"].as_str().unwrap_or(""))).expect("write");
            f.set_len(input["bytes"].as_u64().expect("bytes")).expect("set_len");
            path
        }
        "replace" => {
            let b = read(&base());
            let (from, to) = (p_str(input, "from").as_bytes(), p_str(input, "to").as_bytes());
            assert_eq!(from.len(), to.len(), "replace: same length");
            let at = find(&b, from)
                .unwrap_or_else(|| panic!("{:?} not in the photo", p_str(input, "from")));
            let mut b = b;
            b[at..at + to.len()].copy_from_slice(to);
            write(&dir.join("replaced.jpg"), &b)
        }
        "xmp_add" => {
            let mut b = read(&base());
            for attr in input["attrs"].as_array().expect("attrs") {
                let key = format!("{}=\"", attr.as_str().expect("attr"));
                let start = find(&b, key.as_bytes()).expect("attribute in the XMP") + key.len();
                let end =
                    start + b[start..].iter().position(|&c| c == b'"').expect("closing quote");
                let v: f64 =
                    std::str::from_utf8(&b[start..end]).expect("utf-8").parse().expect("a number");
                let mut t = (v + p_f64(input, "add")).rem_euclid(360.0);
                if t > 180.0 {
                    t -= 360.0;
                }
                b = splice_segment(&b, start, end, format!("{t:+.2}").as_bytes());
            }
            write(&dir.join("yaw.jpg"), &b)
        }
        "exif_orientation" => {
            let mut b = read(&base());
            let (e, le) = exif_entry(&b, 0x0112);
            put_u16(&mut b, e + 8, p_u32(input, "value") as u16, le);
            write(&dir.join("orientation.jpg"), &b)
        }
        "exif_focal" => {
            let mut b = read(&base());
            let t = exif_tiff(&b);
            let (e, le) = exif_entry(&b, 0x920A);
            let off = {
                let v: [u8; 4] = b[e + 8..e + 12].try_into().expect("4");
                (if le { u32::from_le_bytes(v) } else { u32::from_be_bytes(v) }) as usize
            };
            put_u32(&mut b, t + off, p_u32(input, "focal_mm"), le);
            put_u32(&mut b, t + off + 4, 1, le);
            let (e, le) = exif_entry(&b, 0xA405);
            put_u16(&mut b, e + 8, p_u32(input, "focal_35mm") as u16, le);
            write(&dir.join("focal.jpg"), &b)
        }
        "resize" => {
            let img = image::load_from_memory(&read(&base())).expect("decode base");
            let small = img.resize_exact(
                p_u32(input, "width"),
                p_u32(input, "height"),
                image::imageops::FilterType::Triangle,
            );
            write(
                &dir.join("small.jpg"),
                &encode(&image::DynamicImage::ImageRgb8(small.to_rgb8()), image::ImageFormat::Jpeg),
            )
        }
        "app_junk" => {
            let b = read(&base());
            let mut rng = Rng(input["seed"].as_u64().unwrap_or(1) | 1);
            let mut left = input["bytes"].as_u64().expect("bytes") as usize;
            let mut out = b[..2].to_vec();
            while left > 0 {
                let n = left.min(65_533);
                out.extend_from_slice(&[0xFF, 0xE9]);
                out.extend_from_slice(&((n + 2) as u16).to_be_bytes());
                out.extend((0..n).map(|_| rng.byte()));
                left -= n;
            }
            out.extend_from_slice(&b[2..]);
            write(&dir.join("junk.jpg"), &out)
        }
        "bundle_truncate" => {
            let b = read(bundle);
            let n = match input["bytes"].as_u64() {
                Some(n) => n as usize,
                None => (b.len() as f64 * p_f64(input, "fraction")) as usize,
            };
            write(&dir.join("cut.skyloc"), &b[..n])
        }
        "bundle_flip" => {
            let mut b = read(bundle);
            let at = p_f64(input, "at");
            match p_str(input, "region") {
                "index" => {
                    let (off, len) = bundle_index(&b);
                    b[off + (len as f64 * at) as usize] ^= 0x10;
                }
                "features" => {
                    for (off, len) in bundle_feature_blocks(&b) {
                        b[off + (len as f64 * at) as usize] ^= 0x10;
                    }
                }
                r => panic!("bundle_flip: unknown region {r:?}"),
            }
            write(&dir.join("flipped.skyloc"), &b)
        }
        "bundle_model_hash" => {
            let mut b = read(bundle);
            let (off, len) = bundle_index(&b);
            let key = b"\"sha256\":\"";
            let at =
                off + find(&b[off..off + len], key).expect("model sha256 in the index") + key.len();
            b[at] = if b[at] == b'0' { b'1' } else { b'0' };
            fix_bundle_crcs(&mut b, true);
            write(&dir.join("model.skyloc"), &b)
        }
        "bundle_version" => {
            let mut b = read(bundle);
            b[8..12].copy_from_slice(&p_u32(input, "version").to_le_bytes());
            fix_bundle_crcs(&mut b, false);
            write(&dir.join("version.skyloc"), &b)
        }
        "ref_folder" => {
            let d = dir.join("reference");
            std::fs::create_dir_all(&d).expect("mkdir");
            for f in input["files"].as_array().expect("files") {
                ref_file(&d, f.as_str().expect("a recipe name"));
            }
            d
        }
        "eval_queries" => {
            std::fs::create_dir_all(dir.join("images")).expect("mkdir");
            let mut csv = String::from("name,latitude,longitude\n");
            for n in input["names"].as_array().expect("names") {
                csv.push_str(&format!("{},50.8,-0.13\n", n.as_str().expect("name")));
            }
            write(&dir.join("queries.csv"), csv.as_bytes());
            dir.to_path_buf()
        }
        "pnp_request" => write(&dir.join("pnp.json"), pnp_request(&input["params"]).as_bytes()),
        other => panic!("unknown generator {other:?}"),
    }
}

// ---------------------------------------------------------------- checking

/// The last JSON object the CLI printed on stdout.
fn last_json(stdout: &str) -> Option<Value> {
    stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str::<Value>(l.trim()).ok().filter(Value::is_object))
}

fn one_of(expected: &Value, got: &Value) -> bool {
    match expected {
        Value::Array(a) => a.contains(got),
        v => v == got,
    }
}

fn short(s: &str, n: usize) -> String {
    let s = s.trim().replace('\n', " ").replace('|', "\\|");
    if s.chars().count() <= n {
        s
    } else {
        format!("{}…", s.chars().take(n).collect::<String>())
    }
}

/// GNSS of a base photo, from its EXIF.
fn exif_gnss(stem: &str) -> LatLon {
    let m = skyloc::imagery::photo::read_metadata(
        &read(&base_photo(stem)),
        &skyloc::imagery::photo::Limits::default(),
    )
    .expect("base photo metadata");
    let g = m.gps.expect("base photo has GNSS");
    LatLon { lat_deg: g.lat_deg, lon_deg: g.lon_deg }
}

fn distance_m(a: LatLon, b: LatLon) -> f64 {
    let r = 6_371_008.8;
    let (p1, p2) = (a.lat_deg.to_radians(), b.lat_deg.to_radians());
    let dp = p2 - p1;
    let dl = (b.lon_deg - a.lon_deg).to_radians();
    let h = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
    2.0 * r * h.sqrt().asin()
}

/// Checks a run against a case's expectation: `Ok(result)` or `Err(why)`, both for the table.
fn check(
    case: &Value,
    run: &Run,
    unchanged_before: Option<&[u8]>,
    input: &Path,
) -> Result<String, String> {
    let expect = &case["expect"];
    if run.timed_out {
        return Err(format!("timed out after {:.0} s (killed)", run.seconds));
    }
    if run.stderr.contains("panicked") {
        return Err(format!("panicked: {}", short(&run.stderr, 200)));
    }
    let code = run
        .code
        .ok_or_else(|| format!("killed by a signal; stderr {}", short(&run.stderr, 200)))?;
    if code == 3 {
        return Err(format!(
            "internal error (exit 3): {} {}",
            short(&run.stdout, 200),
            short(&run.stderr, 200)
        ));
    }
    if let Some(max) = expect["max_seconds"].as_f64() {
        if run.seconds > max {
            return Err(format!("took {:.1} s, over {max} s", run.seconds));
        }
    }
    let json = last_json(&run.stdout);
    let message = json
        .as_ref()
        .and_then(|v| v["error"].as_str().map(str::to_owned))
        .unwrap_or_else(|| run.stderr.trim().to_owned());
    let status = json.as_ref().and_then(|v| v["status"].as_str().map(str::to_owned));
    if let Some(rel) = expect["unchanged"].as_str() {
        let now = std::fs::read(input.join(rel)).unwrap_or_default();
        if Some(now.as_slice()) != unchanged_before {
            return Err(format!("{rel} was changed (exit {code})"));
        }
    }
    if !expect["exit"].is_null() {
        if !one_of(&expect["exit"], &Value::from(code)) {
            let got = match (&status, json.as_ref()) {
                (Some(s), Some(v)) if s != "error" => {
                    format!("status {s}, reason {}", short(v["reason"].as_str().unwrap_or(""), 120))
                }
                _ => short(&message, 160),
            };
            return Err(format!("exit {code}, expected {}: {got}", expect["exit"]));
        }
        let kind = json.as_ref().map(|v| v["kind"].clone()).unwrap_or(Value::Null);
        if !expect["error_kind"].is_null() && !one_of(&expect["error_kind"], &kind) {
            return Err(format!(
                "kind {kind}, expected {}: {}",
                expect["error_kind"],
                short(&message, 160)
            ));
        }
        if let Some(word) = expect["contains"].as_str() {
            if !message.to_lowercase().contains(&word.to_lowercase()) {
                return Err(format!("message lacks {word:?}: {}", short(&message, 200)));
            }
        }
        if let Some(max) = expect["max_message_len"].as_u64() {
            if message.len() as u64 > max {
                return Err(format!(
                    "message is {} bytes, over {max}: {}",
                    message.len(),
                    short(&message, 120)
                ));
            }
        }
        let kind = kind.as_str().map_or(String::new(), |k| format!(" {k}"));
        return Ok(format!("exit {code}{kind}: {}", short(&message, 110)));
    }
    // Expectations about a located photo.
    let v = json.ok_or_else(|| format!("exit {code}, no JSON report: {}", short(&message, 160)))?;
    let status = status.unwrap_or_default();
    if status == "error" {
        return Err(format!("exit {code} {}: {}", v["kind"], short(&message, 160)));
    }
    let reason = short(v["reason"].as_str().unwrap_or(""), 90);
    if code != 0 {
        return Err(format!("exit {code} with status {status}"));
    }
    if expect["status"].as_str() == Some("not_localized") {
        return if status == "not_localized" {
            Ok(format!("not_localized: {reason}"))
        } else {
            Err(format!("{status} at {}, {} (expected not_localized)", v["lat"], v["lon"]))
        };
    }
    let (limit, must_localize) =
        match (expect["honest"].as_f64(), expect["localized_within"].as_f64()) {
            (Some(m), _) => (m, false),
            (None, Some(m)) => (m, true),
            _ => return Err(format!("unknown expectation {expect}")),
        };
    if status == "not_localized" {
        return if must_localize {
            Err(format!("not_localized: {reason}"))
        } else {
            Ok(format!("not_localized: {reason}"))
        };
    }
    let stem = case["input"]["base"].as_str().ok_or("an honest case needs input.base")?;
    let (lat, lon) = (v["lat"].as_f64(), v["lon"].as_f64());
    let (Some(lat), Some(lon)) = (lat, lon) else {
        return Err(format!("{status} without lat/lon"));
    };
    let d = distance_m(LatLon { lat_deg: lat, lon_deg: lon }, exif_gnss(stem));
    if d <= limit {
        Ok(format!("localized {d:.1} m from the EXIF GNSS"))
    } else {
        Err(format!(
            "confident wrong fix: localized {d:.1} m from the photo's EXIF GNSS (limit {limit} m)"
        ))
    }
}

fn substitute(arg: &str, input: &Path, bundle: &Path, out: &Path) -> String {
    let s = |p: &Path| p.to_str().expect("utf-8 path").to_owned();
    arg.replace("{input}", &s(input))
        .replace("{bundle}", &s(bundle))
        .replace("{photo}", &s(&base_photo("DJI_0033")))
        .replace("{out}", &s(out))
}

/// The photo and bundle cases' inputs kept for the page ([`SKYLOC_HOSTILE_EXPORT`](self)).
struct Export {
    dir: PathBuf,
    cases: Vec<Value>,
}

impl Export {
    fn new(dir: PathBuf, bundle: &Path) -> Export {
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("export dir");
        std::fs::copy(bundle, dir.join("brighton.skyb")).expect("copy the shared bundle");
        Export { dir, cases: Vec::new() }
    }

    /// Keeps `input` of a photo or bundle case when it is a regular file
    /// (not `/dev/zero`, which a page cannot be given).
    fn add(&mut self, case: &Value, input: &Path) {
        let kind = case["kind"].as_str().unwrap_or("");
        let is_file = std::fs::metadata(input).is_ok_and(|m| m.is_file());
        if !matches!(kind, "photo" | "bundle") || !is_file {
            return;
        }
        let id = case["id"].as_str().expect("id");
        let name = input.file_name().and_then(|n| n.to_str()).expect("utf-8 name");
        std::fs::create_dir_all(self.dir.join(id)).expect("case dir");
        std::fs::copy(input, self.dir.join(id).join(name)).expect("copy the input");
        let gnss = case["input"]["base"].as_str().map(|stem| {
            let g = exif_gnss(stem);
            serde_json::json!({ "lat": g.lat_deg, "lon": g.lon_deg })
        });
        self.cases.push(serde_json::json!({
            "id": id,
            "kind": kind,
            "what": case["what"],
            "file": format!("{id}/{name}"),
            "expect": case["expect"],
            "gnss": gnss,
            "photo": base_photo("DJI_0033"),
            "photo_gnss": { "lat": exif_gnss("DJI_0033").lat_deg, "lon": exif_gnss("DJI_0033").lon_deg },
        }));
    }

    fn finish(self) {
        let manifest = serde_json::json!({ "bundle": "brighton.skyb", "cases": self.cases });
        let text = serde_json::to_string_pretty(&manifest).expect("manifest");
        std::fs::write(self.dir.join("manifest.json"), text).expect("write the manifest");
    }
}

fn describe_expect(e: &Value) -> String {
    if let Some(m) = e["honest"].as_f64() {
        return format!("not_localized, or within {m} m of the EXIF GNSS");
    }
    if let Some(m) = e["localized_within"].as_f64() {
        return format!("localized within {m} m of the EXIF GNSS");
    }
    if let Some(s) = e["status"].as_str() {
        return s.to_owned();
    }
    let flat = |v: &Value| match v {
        Value::Array(a) => a
            .iter()
            .map(|x| x.to_string().trim_matches('"').to_owned())
            .collect::<Vec<_>>()
            .join(" or "),
        Value::Null => String::new(),
        v => v.to_string().trim_matches('"').to_owned(),
    };
    let mut s = format!("exit {}", flat(&e["exit"]));
    if !e["error_kind"].is_null() {
        s.push_str(&format!(", {}", flat(&e["error_kind"])));
    }
    if let Some(w) = e["contains"].as_str() {
        s.push_str(&format!(", says “{w}”"));
    }
    if let Some(n) = e["max_message_len"].as_u64() {
        s.push_str(&format!(", message ≤ {n} bytes"));
    }
    if let Some(r) = e["unchanged"].as_str() {
        s.push_str(&format!(", {r} untouched"));
    }
    if let Some(t) = e["max_seconds"].as_f64() {
        s.push_str(&format!(", within {t} s"));
    }
    s
}

fn markdown(cases: &[Value], results: &[(String, Result<String, String>)]) -> String {
    let mut md = String::from(
        "# Hostile inputs\n\n\
         Generated by `tests/hostile.rs` from `tests/hostile/cases.json`; do not edit by hand. \
         Regenerate with\n\n\
         ```sh\nSKYLOC_HOSTILE_MARKDOWN=$PWD/docs/hostile-inputs.md cargo test --test hostile -- --nocapture\n```\n\n\
         Run the table with `cargo test --test hostile -- --nocapture` (one line per case; the test fails listing \
         every failing case). Each input is generated at test time into a temporary folder from the real \
         Brighton data (`../shared/data`, or `$SKYLOC_DATA`); photo and bundle cases locate against a \
         Brighton-only bundle built once (`--tile-side-m 40 --max-keypoints 512`). An internal error (exit 3), a \
         panic or a run past its time limit (120 s unless stated) always fails a case.\n\n\
         The photo and bundle cases whose input is a file (all but `/dev/zero`) also run in the page, in \
         `scripts/test.sh`'s browser step (`tests/e2e/hostile.mjs`, fed by `SKYLOC_HOSTILE_EXPORT`): each \
         photo is dropped and each bundle opened in one page with that same bundle as its only region, with \
         the same expectation; the worker must never restart, every result must stay listed, and the stored \
         region must still localize at the end.\n\n\
         | id | kind | input | expected | result of the last run |\n|---|---|---|---|---|\n",
    );
    for (case, (id, r)) in cases.iter().zip(results) {
        let result = match r {
            Ok(s) => format!("ok — {s}"),
            Err(s) => format!("**FAILED** — {}", short(s, 200)),
        };
        md.push_str(&format!(
            "| `{id}` | {} | {} | {} | {} |\n",
            case["kind"].as_str().unwrap_or(""),
            short(case["what"].as_str().unwrap_or(""), 200),
            short(&describe_expect(&case["expect"]), 200),
            short(&result, 260),
        ));
    }
    md
}

#[test]
fn hostile_inputs_fail_clearly() {
    let text =
        std::fs::read_to_string(manifest().join("tests/hostile/cases.json")).expect("cases.json");
    let cases: Vec<Value> = serde_json::from_str(&text).expect("cases.json is a JSON array");
    let mut ids = std::collections::HashSet::new();
    for c in &cases {
        assert!(ids.insert(c["id"].as_str().expect("id").to_owned()), "duplicate id {}", c["id"]);
        assert!(
            ["photo", "bundle", "reference", "cli"].contains(&c["kind"].as_str().unwrap_or("")),
            "{}",
            c["id"]
        );
    }
    let only: Option<Vec<String>> = std::env::var("SKYLOC_HOSTILE_ONLY")
        .ok()
        .map(|s| s.split(',').map(str::to_owned).collect());
    let cases: Vec<Value> = cases
        .into_iter()
        .filter(|c| {
            only.as_ref().is_none_or(|o| o.iter().any(|id| id == c["id"].as_str().unwrap_or("")))
        })
        .collect();
    let tmp = std::env::temp_dir().join(format!("skyloc-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");
    let bundle = shared_bundle(&tmp);
    let mut export =
        std::env::var_os("SKYLOC_HOSTILE_EXPORT").map(|d| Export::new(d.into(), &bundle));
    let mut results = Vec::new();
    for case in &cases {
        let id = case["id"].as_str().expect("id").to_owned();
        let dir = tmp.join(&id);
        std::fs::create_dir_all(&dir).expect("case dir");
        let input = make_input(&case["input"], &dir, &bundle);
        if let Some(e) = export.as_mut() {
            e.add(case, &input);
        }
        let out = dir.join("out.skyloc");
        let args: Vec<String> = case["args"]
            .as_array()
            .expect("args")
            .iter()
            .map(|a| substitute(a.as_str().expect("arg"), &input, &bundle, &out))
            .collect();
        let unchanged = case["expect"]["unchanged"].as_str().map(|r| read(&input.join(r)));
        let limit = case["expect"]["max_seconds"]
            .as_f64()
            .map_or(CASE_TIMEOUT_S, |s| (s.ceil() as u64).max(1) * 2);
        let run = run_cli(&args, Duration::from_secs(limit.min(CASE_TIMEOUT_S)));
        let r = check(case, &run, unchanged.as_deref(), &input);
        match &r {
            Ok(s) => println!("{id}: ok ({:.1} s; {s})", run.seconds),
            Err(why) => println!("{id}: FAILED ({why})"),
        }
        results.push((id, r));
        let _ = std::fs::remove_dir_all(&dir);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    if let Some(e) = export {
        e.finish();
    }
    if let Ok(path) = std::env::var("SKYLOC_HOSTILE_MARKDOWN") {
        // Paths of this run read as `$TMP/…` and `./…` so the file only changes with the results.
        let md = markdown(&cases, &results)
            .replace(tmp.to_str().expect("utf-8 path"), "$TMP")
            .replace(manifest().to_str().expect("utf-8 path"), ".");
        std::fs::write(&path, md).expect("write the markdown");
    }
    let failed: Vec<String> = results
        .iter()
        .filter_map(|(id, r)| r.as_ref().err().map(|why| format!("{id}: {why}")))
        .collect();
    assert!(
        failed.is_empty(),
        "{} of {} hostile cases failed:\n{}",
        failed.len(),
        results.len(),
        failed.join("\n")
    );
}

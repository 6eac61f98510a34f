//! JavaScript bindings for the browser Web Worker (`wasm32` only).
//!
//! The worker creates one [`Localizer`] from the model's and the bundle's
//! bytes, then calls `locate(photoBytes, progress)` per photo. Errors become
//! JS `Error`s whose message starts with the error kind (`bad_input:`,
//! `unsupported:`, `limits:`, `internal:`) so the page can word its message;
//! a failed run leaves the localizer usable for the next photo.

use js_sys::{Function, Reflect};
use serde::Serialize;
use wasm_bindgen::prelude::*;

use crate::error::{Error, ErrorKind};
use crate::features::extractor::Extractor;
use crate::features::inference::Network;
use crate::geo::georef::Crs;
use crate::imagery::photo::Limits;
use crate::pipeline::localize::{LocateOptions, Observer, Progress};
use crate::region::bundle::{Bundle, BundleLimits, ByteSource};

fn js_error(e: &Error) -> JsError {
    let (kind, shown) = match e.kind() {
        ErrorKind::BadInput => ("bad_input", "bad input: "),
        ErrorKind::Unsupported => ("unsupported", "unsupported: "),
        ErrorKind::Limits => ("limits", "limit exceeded: "),
        ErrorKind::Internal => ("internal", "internal error: "),
    };
    let text = e.to_string();
    JsError::new(&format!("{kind}: {}", text.strip_prefix(shown).unwrap_or(&text)))
}

fn to_js<T: Serialize>(v: &T) -> Result<JsValue, JsError> {
    v.serialize(&serde_wasm_bindgen::Serializer::json_compatible())
        .map_err(|e| js_error(&Error::internal("serializing for JavaScript", e.to_string())))
}

/// The pipeline, loaded in the worker.
#[wasm_bindgen]
pub struct Localizer {
    inner: crate::pipeline::localize::Localizer,
}

#[derive(Serialize)]
struct TileInfo {
    id: usize,
    name: String,
    region: String,
    corners: Vec<[f64; 2]>,
    centre: [f64; 2],
    image_mime: String,
}

#[derive(Serialize)]
struct RegionInfo {
    name: String,
    bounds: [[f64; 2]; 2],
    tiles: usize,
}

struct JsObserver<'a> {
    progress: &'a Function,
}

fn now_ms() -> f64 {
    let perf = Reflect::get(&js_sys::global(), &JsValue::from_str("performance")).ok();
    let now = perf
        .as_ref()
        .and_then(|p| Reflect::get(p, &JsValue::from_str("now")).ok().map(|f| (p.clone(), f)));
    match now {
        Some((p, f)) if f.is_function() => Function::from(f)
            .call0(&p)
            .ok()
            .and_then(|v| v.as_f64())
            .unwrap_or_else(js_sys::Date::now),
        _ => js_sys::Date::now(),
    }
}

impl Observer for JsObserver<'_> {
    fn now_ms(&mut self) -> f64 {
        now_ms()
    }

    fn progress(&mut self, p: Progress) -> crate::Result<()> {
        let ev = p
            .serialize(&serde_wasm_bindgen::Serializer::json_compatible())
            .map_err(|e| Error::internal("progress", e.to_string()))?;
        match self.progress.call1(&JsValue::NULL, &ev) {
            Ok(v) if v.as_bool() == Some(false) => {
                Err(Error::bad_input("run", "cancelled by the user"))
            }
            _ => Ok(()),
        }
    }
}

impl Localizer {
    /// The bundle's tiles (with their ids) that have latitude/longitude:
    /// tiles of a local metric frame have no place on the map.
    fn mappable_tiles(&self) -> impl Iterator<Item = (usize, &crate::region::bundle::TileEntry)> {
        self.inner
            .bundle()
            .entries()
            .iter()
            .enumerate()
            .filter(|(_, e)| e.georef.transform.crs != Crs::LocalMetric)
    }
}

/// A bundle served by the page's own origin, read by HTTP `Range` requests:
/// synchronous `XMLHttpRequest`s, which a Web Worker may make (the worker
/// runs the pipeline synchronously, and the reads happen inside it).
struct HttpRangeSource {
    url: String,
    len: u64,
}

impl HttpRangeSource {
    fn fetch(&self, offset: u64, buf: &mut [u8]) -> std::result::Result<(), String> {
        let last = offset + buf.len() as u64 - 1;
        let xhr = web_sys::XmlHttpRequest::new().map_err(describe_js)?;
        xhr.open_with_async("GET", &self.url, false).map_err(describe_js)?;
        xhr.set_request_header("Range", &format!("bytes={offset}-{last}")).map_err(describe_js)?;
        xhr.set_response_type(web_sys::XmlHttpRequestResponseType::Arraybuffer);
        xhr.send().map_err(describe_js)?;
        let status = xhr.status().map_err(describe_js)?;
        let whole = status == 200 && offset == 0 && buf.len() as u64 == self.len;
        if status != 206 && !whole {
            return Err(format!(
                "HTTP {status} for bytes {offset}–{last} (the server must answer Range requests)"
            ));
        }
        let body = js_sys::Uint8Array::new(&xhr.response().map_err(describe_js)?);
        if body.length() as usize != buf.len() {
            return Err(format!("{} bytes came for the {} asked", body.length(), buf.len()));
        }
        body.copy_to(buf);
        Ok(())
    }
}

impl ByteSource for HttpRangeSource {
    fn len(&self) -> u64 {
        self.len
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> crate::Result<()> {
        if buf.is_empty() {
            return Ok(());
        }
        if offset.checked_add(buf.len() as u64).is_none_or(|end| end > self.len) {
            return Err(Error::bad_input(
                "bundle",
                format!("bytes past its end ({}) asked", self.len),
            ));
        }
        self.fetch(offset, buf).map_err(|why| Error::bad_input(format!("bundle {}", self.url), why))
    }
}

/// A user's bundle file (a `File` is a `Blob`), read slice by slice with
/// `FileReaderSync`: nothing but the slices a photo needs is copied.
struct BlobSource {
    blob: web_sys::Blob,
}

// A `Blob` handle is a JS object, usable only on the thread that made it. This
// build has no WebAssembly threads (no `atomics` target feature), so nothing
// here ever crosses a thread; with threads these impls would not compile.
#[cfg(not(target_feature = "atomics"))]
unsafe impl Send for BlobSource {}
#[cfg(not(target_feature = "atomics"))]
unsafe impl Sync for BlobSource {}

impl ByteSource for BlobSource {
    fn len(&self) -> u64 {
        self.blob.size() as u64
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> crate::Result<()> {
        if buf.is_empty() {
            return Ok(());
        }
        let end = offset + buf.len() as u64;
        if end > self.len() {
            return Err(Error::bad_input(
                "bundle file",
                format!("bytes past its end ({}) asked", self.len()),
            ));
        }
        let read = || -> std::result::Result<js_sys::Uint8Array, JsValue> {
            let slice = self.blob.slice_with_f64_and_f64(offset as f64, end as f64)?;
            let bytes = web_sys::FileReaderSync::new()?.read_as_array_buffer(&slice)?;
            Ok(js_sys::Uint8Array::new(&bytes))
        };
        let body = read().map_err(|e| Error::bad_input("bundle file", describe_js(e)))?;
        if body.length() as usize != buf.len() {
            return Err(Error::bad_input(
                "bundle file",
                "a slice came back short: was the file changed?",
            ));
        }
        body.copy_to(buf);
        Ok(())
    }
}

/// A JS exception in words.
fn describe_js(e: JsValue) -> String {
    e.as_string()
        .or_else(|| js_sys::Error::try_from(e.clone()).ok().map(|e| String::from(e.message())))
        .unwrap_or_else(|| format!("{e:?}"))
}

impl Localizer {
    fn with_bundle(model: &[u8], bundle: Result<Bundle, Error>) -> Result<Localizer, JsError> {
        let extractor = Extractor::from_onnx_bytes(model, "skyloc").map_err(|e| js_error(&e))?;
        let bundle = bundle.map_err(|e| js_error(&e))?;
        let inner = crate::pipeline::localize::Localizer::new(extractor, bundle)
            .map_err(|e| js_error(&e))?;
        Ok(Localizer { inner })
    }
}

#[wasm_bindgen]
impl Localizer {
    /// Loads the ONNX model and the region bundle (version 1 or 2, checked:
    /// format, checksums of the header and index, model identity; a
    /// version-2 tile's blocks are checked when the tile is read).
    #[wasm_bindgen(constructor)]
    pub fn new(model: &[u8], bundle: &[u8]) -> Result<Localizer, JsError> {
        Self::with_bundle(model, Bundle::from_bytes(bundle, &BundleLimits::default()))
    }

    /// The model's bytes and a version-2 bundle of `len` bytes served at
    /// `url` (the page's own origin) that answers HTTP `Range` requests:
    /// opening reads its header and index, a photo the blocks of its
    /// candidates. Worker only (synchronous requests).
    #[wasm_bindgen(js_name = withBundleUrl)]
    pub fn with_bundle_url(model: &[u8], url: String, len: f64) -> Result<Localizer, JsError> {
        let source = HttpRangeSource { url, len: len as u64 };
        Self::with_bundle(model, Bundle::open(Box::new(source), &BundleLimits::default()))
    }

    /// The model's bytes and a bundle file (a `File` or `Blob`, version 1 or
    /// 2) read in slices: a version-2 file is never copied whole. Worker only
    /// (`FileReaderSync`).
    #[wasm_bindgen(js_name = withBundleFile)]
    pub fn with_bundle_file(model: &[u8], file: web_sys::Blob) -> Result<Localizer, JsError> {
        Self::with_bundle(
            model,
            Bundle::open(Box::new(BlobSource { blob: file }), &BundleLimits::default()),
        )
    }

    /// The tiles that have a place on the map: id, name, region, corners
    /// `[lat, lon]` (TL, TR, BR, BL of the image), centre, image MIME type.
    /// Tiles of a local metric frame (no latitude/longitude) are left out.
    pub fn tiles(&self) -> Result<JsValue, JsError> {
        let mut out = Vec::new();
        for (id, t) in self.mappable_tiles() {
            let g = &t.georef;
            let corners = g.corners_latlon().map_err(|e| js_error(&e))?;
            let c = g.centre_latlon().map_err(|e| js_error(&e))?;
            out.push(TileInfo {
                id,
                name: g.name.clone(),
                region: t.region.clone(),
                corners: corners.iter().map(|p| [p.lat_deg, p.lon_deg]).collect(),
                centre: [c.lat_deg, c.lon_deg],
                image_mime: t.image_mime.clone(),
            });
        }
        to_js(&out)
    }

    /// Image bytes of tile `id`, read from the bundle and checked now (a
    /// damaged image block is an error naming the tile; other tiles still load).
    pub fn tile_image(&self, id: usize) -> Result<Vec<u8>, JsError> {
        self.inner.bundle().image(id).map_err(|e| js_error(&e))
    }

    /// The regions on the map: name, bounds `[[south, west], [north, east]]`,
    /// tile count (local-metric tiles left out, as in [`Localizer::tiles`]).
    pub fn regions(&self) -> Result<JsValue, JsError> {
        let mut out: Vec<RegionInfo> = Vec::new();
        for (_, t) in self.mappable_tiles() {
            let corners = t.georef.corners_latlon().map_err(|e| js_error(&e))?;
            let r = match out.iter_mut().position(|r| r.name == t.region) {
                Some(i) => &mut out[i],
                None => {
                    out.push(RegionInfo {
                        name: t.region.clone(),
                        bounds: [[90.0, 180.0], [-90.0, -180.0]],
                        tiles: 0,
                    });
                    let last = out.len() - 1;
                    &mut out[last]
                }
            };
            r.tiles += 1;
            for p in corners {
                r.bounds[0][0] = r.bounds[0][0].min(p.lat_deg);
                r.bounds[0][1] = r.bounds[0][1].min(p.lon_deg);
                r.bounds[1][0] = r.bounds[1][0].max(p.lat_deg);
                r.bounds[1][1] = r.bounds[1][1].max(p.lon_deg);
            }
        }
        to_js(&out)
    }

    /// Localizes one photo (JPEG/PNG bytes). `progress` is called with
    /// `{stage, done, total, elapsed_ms}`; returning `false` cancels.
    /// `height_veto` (default `true`, [`crate::pipeline::localize::TrustOptions::height_veto`]): `false`
    /// for a flight whose take-off lies well above or below the photographed
    /// ground, where the recorded relative altitude would refuse a right fix.
    pub fn locate(
        &self,
        photo: &[u8],
        progress: &Function,
        height_veto: Option<bool>,
    ) -> Result<JsValue, JsError> {
        let mut obs = JsObserver { progress };
        let mut opts = LocateOptions::default();
        opts.trust.height_veto = height_veto.unwrap_or(opts.trust.height_veto);
        let report = self
            .inner
            .locate(photo, &Limits::default(), &opts, &mut obs)
            .map_err(|e| js_error(&e))?;
        to_js(&report)
    }
}

#[derive(Serialize)]
struct BenchOutputs {
    load_ms: f64,
    run_ms: Vec<f64>,
    outputs: std::collections::BTreeMap<String, Vec<f32>>,
}

/// Times tract on an ONNX model for the page's tract-vs-onnxruntime-web
/// benchmark: load + optimize once, then `runs` runs on `input` (NCHW `f32`,
/// `shape` = `[1, 3, H, W]`). Returns `{load_ms, run_ms: [...], outputs: {name: values}}`.
#[wasm_bindgen]
pub fn bench_model(
    model: &[u8],
    input: &[f32],
    shape: &[u32],
    runs: u32,
) -> Result<JsValue, JsError> {
    let [1, 3, h, w] = shape else {
        return Err(js_error(&Error::bad_input("bench_model", "shape must be [1, 3, H, W]")));
    };
    let t0 = now_ms();
    let net = Network::from_onnx_bytes(model, (*w, *h)).map_err(|e| js_error(&e))?;
    let load_ms = now_ms() - t0;
    let mut run_ms = Vec::new();
    let mut last = Vec::new();
    for _ in 0..runs.max(1) {
        let t = now_ms();
        last = net.run(input).map_err(|e| js_error(&e))?;
        run_ms.push(now_ms() - t);
    }
    let outputs = last.into_iter().map(|o| (o.name, o.data)).collect();
    to_js(&BenchOutputs { load_ms, run_ms, outputs })
}

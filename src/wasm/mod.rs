//! JavaScript bindings for the browser's Web Workers (`wasm32` only).
//!
//! The locate worker creates one [`Localizer`] from the model, opens region
//! bundles into it by id (`addBundleUrl`, `addBundleFile`), chooses which
//! are active (`setActive`: searched together, [`Bundle::union`]) and calls
//! `locateWith(photoBytes, progress, heightVeto, pool)` per photo: the same
//! run as `locate`, its network passes and tile reranks shared with helper
//! workers that each hold a [`Helper`] (module [`helpers`]). A build worker
//! creates one from the model alone and builds a region from dropped files
//! into an Origin Private File System file ([`build`]).
//!
//! Errors become JS `Error`s whose message starts with the error kind
//! (`bad_input:`, `unsupported:`, `limits:`, `internal:`) so the page can
//! word its message; a failed call leaves the localizer as it was.

mod build;
mod helpers;
mod sources;

use std::rc::Rc;

use js_sys::{Function, Reflect};
use serde::Serialize;
use wasm_bindgen::prelude::*;

use crate::error::{Error, ErrorKind};
use crate::features::extractor::Extractor;
use crate::features::inference::{Network, OpTime};
use crate::geo::georef::Crs;
use crate::imagery::photo::Limits;
use crate::pipeline::localize::{LocateOptions, Observer, Progress};
use crate::region::bundle::{Bundle, BundleLimits, TileEntry};
use helpers::{HelperPool, JsOffload};
use sources::{BlobSource, HttpRangeSource};

pub use helpers::Helper;

/// Installs a panic hook that writes the panic's message to the worker's
/// console before the trap (`unreachable`) ends the call: a bug then names
/// its place instead of leaving "unreachable".
#[wasm_bindgen(start)]
pub fn start() {
    std::panic::set_hook(Box::new(|info| {
        let text = JsValue::from_str(&format!("skyloc panicked: {info}"));
        let console = Reflect::get(&js_sys::global(), &JsValue::from_str("console"));
        let error =
            console.as_ref().ok().and_then(|c| Reflect::get(c, &JsValue::from_str("error")).ok());
        if let (Ok(c), Some(f)) =
            (console.as_ref(), error.and_then(|f| f.dyn_into::<Function>().ok()))
        {
            let _ = f.call1(c, &text);
        }
    }));
}

/// Id of the bundle the constructors open (and make active).
pub const DEFAULT_BUNDLE_ID: &str = "default";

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

/// The pipeline, loaded in a worker: the network and the opened bundles.
#[wasm_bindgen]
pub struct Localizer {
    extractor: Extractor,
    /// Opened bundles by the page's id, in the order they were opened.
    bundles: Vec<(String, Bundle)>,
    /// The active bundles' ids, in search order.
    active: Vec<String>,
    /// The pipeline over the active bundles' union; `None` when none is
    /// active. Shared with the runs under way ([`Localizer::locate_with`]).
    inner: Option<Rc<crate::pipeline::localize::Localizer>>,
}

#[derive(Serialize)]
struct TileInfo {
    id: usize,
    bundle: String,
    name: String,
    region: String,
    corners: Vec<[f64; 2]>,
    centre: [f64; 2],
    image_mime: String,
    /// The tile's size in pixels (its map image may be smaller).
    width_px: u32,
    height_px: u32,
}

#[derive(Serialize)]
struct RegionInfo {
    name: String,
    bundle: String,
    /// `[[south, west], [north, east]]`; `None` for a local metric region.
    bounds: Option<[[f64; 2]; 2]>,
    tiles: usize,
}

#[derive(Serialize)]
struct BundleInfo {
    id: String,
    version: u32,
    tiles: usize,
    model: String,
    regions: Vec<RegionInfo>,
    tiling: crate::region::bundle::TilingInfo,
}

/// `[[south, west], [north, east]]` that any point extends.
const EMPTY_BOUNDS: [[f64; 2]; 2] = [[90.0, 180.0], [-90.0, -180.0]];

/// Extends `b` (`[[south, west], [north, east]]`, degrees) over the corners of `g`.
fn grow_bounds(b: &mut [[f64; 2]; 2], g: &crate::geo::georef::TileGeoref) -> Result<(), Error> {
    for p in g.corners_latlon()? {
        b[0][0] = b[0][0].min(p.lat_deg);
        b[0][1] = b[0][1].min(p.lon_deg);
        b[1][0] = b[1][0].max(p.lat_deg);
        b[1][1] = b[1][1].max(p.lon_deg);
    }
    Ok(())
}

/// The regions of `bundle` (id `id`): tile counts and lat/lon bounds.
fn regions_of<'a>(
    id: &str,
    entries: impl Iterator<Item = &'a TileEntry>,
) -> Result<Vec<RegionInfo>, Error> {
    let mut out: Vec<RegionInfo> = Vec::new();
    for t in entries {
        let i = match out.iter().position(|r| r.name == t.region) {
            Some(i) => i,
            None => {
                out.push(RegionInfo {
                    name: t.region.clone(),
                    bundle: id.to_owned(),
                    bounds: None,
                    tiles: 0,
                });
                out.len() - 1
            }
        };
        let r = &mut out[i];
        r.tiles += 1;
        if t.georef.transform.crs == Crs::LocalMetric {
            continue;
        }
        grow_bounds(r.bounds.get_or_insert(EMPTY_BOUNDS), &t.georef)?;
    }
    Ok(out)
}

impl Localizer {
    fn from_model(model: &[u8]) -> Result<Localizer, Error> {
        let extractor = Extractor::from_onnx_bytes(model, "skyloc")?;
        Ok(Localizer { extractor, bundles: Vec::new(), active: Vec::new(), inner: None })
    }

    fn with_bundle(model: &[u8], bundle: Result<Bundle, Error>) -> Result<Localizer, JsError> {
        let mut l = Localizer::from_model(model).map_err(|e| js_error(&e))?;
        l.add(DEFAULT_BUNDLE_ID, bundle).map_err(|e| js_error(&e))?;
        l.activate(vec![DEFAULT_BUNDLE_ID.to_owned()]).map_err(|e| js_error(&e))?;
        Ok(l)
    }

    /// Opens `bundle` as `id` (replacing a bundle of that id; an active one
    /// stays active), checked against the model.
    fn add(&mut self, id: &str, bundle: Result<Bundle, Error>) -> Result<BundleInfo, Error> {
        let bundle = bundle?;
        bundle.check_model(&self.extractor.model().sha256)?;
        if bundle.is_empty() {
            return Err(Error::bad_input("region bundle", "it has no tiles"));
        }
        let info = BundleInfo {
            id: id.to_owned(),
            version: bundle.version(),
            tiles: bundle.len(),
            model: bundle.model().name.clone(),
            regions: regions_of(id, bundle.entries().iter())?,
            tiling: bundle.tiling().clone(),
        };
        let before = self.bundles.iter().position(|(b, _)| b == id);
        let old = match before {
            Some(i) => Some(std::mem::replace(&mut self.bundles[i].1, bundle)),
            None => {
                self.bundles.push((id.to_owned(), bundle));
                None
            }
        };
        if self.active.iter().any(|a| a == id) {
            if let Err(e) = self.activate(self.active.clone()) {
                match (before, old) {
                    (Some(i), Some(o)) => self.bundles[i].1 = o,
                    _ => {
                        self.bundles.pop();
                    }
                }
                return Err(e);
            }
        }
        Ok(info)
    }

    /// Makes the bundles `ids` active, searched together; on an error the
    /// active set is unchanged.
    fn activate(&mut self, ids: Vec<String>) -> Result<(), Error> {
        let mut parts = Vec::with_capacity(ids.len());
        for id in &ids {
            let b = self.bundles.iter().find(|(b, _)| b == id);
            let b = b.ok_or_else(|| Error::bad_input(format!("region {id}"), "is not open"))?;
            parts.push(b.1.clone());
        }
        let inner = match parts.len() {
            0 => None,
            1 => Some(crate::pipeline::localize::Localizer::new(
                self.extractor.clone(),
                parts.remove(0),
            )?),
            _ => Some(crate::pipeline::localize::Localizer::new(
                self.extractor.clone(),
                Bundle::union(parts)?,
            )?),
        }
        .map(Rc::new);
        self.inner = inner;
        self.active = ids;
        Ok(())
    }

    /// The pipeline over the active bundles.
    fn pipeline(&self) -> Result<&Rc<crate::pipeline::localize::Localizer>, Error> {
        self.inner.as_ref().ok_or_else(|| {
            Error::bad_input("regions", "none is active: open, build or switch on a region")
        })
    }

    /// The active bundle holding the union's tile `id`.
    fn bundle_of(&self, id: usize) -> String {
        let mut start = 0;
        for a in &self.active {
            let n = self.bundles.iter().find(|(b, _)| b == a).map_or(0, |(_, b)| b.len());
            if id < start + n {
                return a.clone();
            }
            start += n;
        }
        String::new()
    }
}

#[wasm_bindgen]
impl Localizer {
    /// Loads the ONNX model and the region bundle (version 1 or 2, checked:
    /// format, checksums of the header and index, model identity; a
    /// version-2 tile's blocks are checked when the tile is read), opened
    /// as [`DEFAULT_BUNDLE_ID`] and active.
    #[wasm_bindgen(constructor)]
    pub fn new(model: &[u8], bundle: &[u8]) -> Result<Localizer, JsError> {
        Self::with_bundle(model, Bundle::from_bytes(bundle, &BundleLimits::default()))
    }

    /// The model alone: no region open (for a build worker, or a page
    /// whose regions are opened after).
    #[wasm_bindgen(js_name = withModel)]
    pub fn with_model(model: &[u8]) -> Result<Localizer, JsError> {
        Localizer::from_model(model).map_err(|e| js_error(&e))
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

    /// Opens the bundle served at `url` (`len` bytes, HTTP `Range`) as `id`.
    /// Returns `{id, version, tiles, model, regions: [{name, bundle, bounds, tiles}], tiling}`.
    #[wasm_bindgen(js_name = addBundleUrl)]
    pub fn add_bundle_url(
        &mut self,
        id: String,
        url: String,
        len: f64,
    ) -> Result<JsValue, JsError> {
        let source = HttpRangeSource { url, len: len as u64 };
        let opened = Bundle::open(Box::new(source), &BundleLimits::default());
        to_js(&self.add(&id, opened).map_err(|e| js_error(&e))?)
    }

    /// Opens a bundle file (a user's `File`, or an Origin Private File
    /// System file's `getFile()`) as `id`, read in slices. Returns as
    /// [`Localizer::add_bundle_url`].
    #[wasm_bindgen(js_name = addBundleFile)]
    pub fn add_bundle_file(&mut self, id: String, file: web_sys::Blob) -> Result<JsValue, JsError> {
        let opened = Bundle::open(Box::new(BlobSource { blob: file }), &BundleLimits::default());
        to_js(&self.add(&id, opened).map_err(|e| js_error(&e))?)
    }

    /// Closes bundle `id` (no error when it is not open); an active one
    /// leaves the active set.
    #[wasm_bindgen(js_name = removeBundle)]
    pub fn remove_bundle(&mut self, id: String) -> Result<(), JsError> {
        if self.active.contains(&id) {
            let rest: Vec<String> = self.active.iter().filter(|a| **a != id).cloned().collect();
            self.activate(rest).map_err(|e| js_error(&e))?;
        }
        self.bundles.retain(|(b, _)| *b != id);
        Ok(())
    }

    /// Makes the open bundles `ids` active: a photo is searched in all of
    /// them at once. Errors (an id not open, two bundles of the same imagery,
    /// another model) leave the active set as it was.
    #[wasm_bindgen(js_name = setActive)]
    pub fn set_active(&mut self, ids: Vec<String>) -> Result<(), JsError> {
        self.activate(ids).map_err(|e| js_error(&e))
    }

    /// The ids of the active bundles.
    pub fn active(&self) -> Vec<String> {
        self.active.clone()
    }

    /// The active tiles that have a place on the map: id, bundle, name,
    /// region, corners `[lat, lon]` (TL, TR, BR, BL of the image), centre,
    /// image MIME type, size in pixels. Tiles of a local metric frame (no latitude/longitude)
    /// are left out. Ids are those of a report's tiles.
    pub fn tiles(&self) -> Result<JsValue, JsError> {
        let Some(inner) = &self.inner else { return to_js(&Vec::<TileInfo>::new()) };
        let mut out = Vec::new();
        for (id, t) in inner.bundle().entries().iter().enumerate() {
            if t.georef.transform.crs == Crs::LocalMetric {
                continue;
            }
            let g = &t.georef;
            let corners = g.corners_latlon().map_err(|e| js_error(&e))?;
            let c = g.centre_latlon().map_err(|e| js_error(&e))?;
            out.push(TileInfo {
                id,
                bundle: self.bundle_of(id),
                name: g.name.clone(),
                region: t.region.clone(),
                corners: corners.iter().map(|p| [p.lat_deg, p.lon_deg]).collect(),
                centre: [c.lat_deg, c.lon_deg],
                image_mime: t.image_mime.clone(),
                width_px: g.width,
                height_px: g.height,
            });
        }
        to_js(&out)
    }

    /// Image bytes of active tile `id`, read from its bundle and checked now
    /// (a damaged image block is an error naming the tile; other tiles still load).
    pub fn tile_image(&self, id: usize) -> Result<Vec<u8>, JsError> {
        let inner = self.pipeline().map_err(|e| js_error(&e))?;
        inner.bundle().image(id).map_err(|e| js_error(&e))
    }

    /// The active regions on the map: name, bundle, bounds `[[south, west],
    /// [north, east]]`, tile count (local-metric regions are left out).
    pub fn regions(&self) -> Result<JsValue, JsError> {
        let mut out = Vec::new();
        for a in &self.active {
            if let Some((_, b)) = self.bundles.iter().find(|(id, _)| id == a) {
                let rs = regions_of(a, b.entries().iter()).map_err(|e| js_error(&e))?;
                out.extend(rs.into_iter().filter(|r| r.bounds.is_some()));
            }
        }
        to_js(&out)
    }

    /// Localizes one photo (JPEG/PNG bytes) against the active bundles.
    /// `progress` is called with `{stage, done, total, elapsed_ms}`;
    /// returning `false` cancels. `height_veto` (default `true`,
    /// [`crate::pipeline::localize::TrustOptions::height_veto`]): `false` for
    /// a flight whose take-off lies well above or below the photographed
    /// ground, where the recorded relative altitude would refuse a right fix.
    pub fn locate(
        &self,
        photo: &[u8],
        progress: &Function,
        height_veto: Option<bool>,
    ) -> Result<JsValue, JsError> {
        let inner = self.pipeline().map_err(|e| js_error(&e))?;
        let mut obs = JsObserver { progress };
        let mut opts = LocateOptions::default();
        opts.trust.height_veto = height_veto.unwrap_or(opts.trust.height_veto);
        let report =
            inner.locate(photo, &Limits::default(), &opts, &mut obs).map_err(|e| js_error(&e))?;
        to_js(&report)
    }

    /// [`Localizer::locate`] with its network passes and tile reranks
    /// shared with the helper workers of `pool` (module [`helpers`]): a
    /// promise of the same report. The run keeps the bundles active when it
    /// started, whatever changes meanwhile.
    #[wasm_bindgen(js_name = locateWith)]
    pub fn locate_with(
        &self,
        photo: Vec<u8>,
        progress: Function,
        height_veto: Option<bool>,
        pool: HelperPool,
    ) -> Result<js_sys::Promise, JsError> {
        let inner = Rc::clone(self.pipeline().map_err(|e| js_error(&e))?);
        let mut opts = LocateOptions::default();
        opts.trust.height_veto = height_veto.unwrap_or(opts.trust.height_veto);
        Ok(wasm_bindgen_futures::future_to_promise(async move {
            let mut obs = JsObserver { progress: &progress };
            let offload = JsOffload(pool);
            let report = inner
                .locate_offloaded(&photo, &Limits::default(), &opts, &mut obs, Some(&offload))
                .await
                .map_err(|e| JsValue::from(js_error(&e)))?;
            to_js(&report).map_err(JsValue::from)
        }))
    }
}

#[derive(Serialize)]
struct RetrievalTimes {
    run_ms: Vec<f64>,
    tiles: usize,
    dim: usize,
    views: usize,
}

/// Times the exact global top-50 ([`crate::pipeline::retrieval::top_k`]) on
/// `tiles` synthetic unit descriptors of `dim` values (seeded) against
/// `views` query views, `runs` times: the page's retrieval at a region's
/// scale, without a bundle of that size. Returns `{run_ms, tiles, dim, views}`.
#[wasm_bindgen]
pub fn bench_retrieval(tiles: u32, dim: u32, views: u32, runs: u32) -> Result<JsValue, JsError> {
    let (n, d) = (tiles as usize, dim.max(1) as usize);
    let mut rng = crate::rng::SplitMix64::new(11);
    let mut unit = |len: usize| -> Vec<f32> {
        let v: Vec<f32> =
            (0..len).map(|_| (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32 - 0.5).collect();
        let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
        v.into_iter().map(|x| x / norm).collect()
    };
    let rows: Vec<f32> = (0..n).flat_map(|_| unit(d)).collect();
    let queries: Vec<Vec<f32>> = (0..views.max(1)).map(|_| unit(d)).collect();
    let mut run_ms = Vec::new();
    for _ in 0..runs.max(1) {
        let t = now_ms();
        crate::pipeline::retrieval::top_k(&queries, &rows, d, 50).map_err(|e| js_error(&e))?;
        run_ms.push(now_ms() - t);
    }
    to_js(&RetrievalTimes { run_ms, tiles: n, dim: d, views: queries.len() })
}

#[derive(Serialize)]
struct BenchOutputs {
    load_ms: f64,
    run_ms: Vec<f64>,
    outputs: std::collections::BTreeMap<String, Vec<f32>>,
    /// With `profile_runs` > 0: tract's time per kind of operator.
    profile: Option<BenchProfile>,
}

#[derive(Serialize)]
struct BenchProfile {
    runs: u32,
    ops: Vec<OpTime>,
}

/// Times tract on an ONNX model for the page's tract-vs-onnxruntime-web
/// benchmark: load + optimize once, then `runs` runs on `input` (NCHW `f32`,
/// `shape` = `[1, 3, H, W]`), then, when `profile_runs` > 0, that many more
/// with every node timed ([`Network::profile`]; the clock reads slow each
/// node a little, so these runs are not the pass's time). Returns
/// `{load_ms, run_ms: [...], outputs: {name: values}, profile: {runs, ops:
/// [{op, nodes, ms}]} | null}`.
#[wasm_bindgen]
pub fn bench_model(
    model: &[u8],
    input: &[f32],
    shape: &[u32],
    runs: u32,
    profile_runs: u32,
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
    let profile = match profile_runs {
        0 => None,
        n => {
            let ops = net.profile(input, n as usize, &now_ms).map_err(|e| js_error(&e))?;
            Some(BenchProfile { runs: n, ops })
        }
    };
    to_js(&BenchOutputs { load_ms, run_ms, outputs, profile })
}

//! Building a region in the page: the same [`crate::region::build`] as
//! `skyloc bundle`, over the files a user dropped ([`BlobFiles`]), written
//! into an Origin Private File System file ([`SyncHandleSink`]).
//!
//! The build worker calls, in order: `autoTileSides(photos)` (when photos
//! were dropped), `planRegion(names, files, options)` to show what the build
//! will make, then `buildRegion(names, files, options, handle, progress)`.

use js_sys::{Array, Function};
use serde::{Deserialize, Serialize};
use wasm_bindgen::prelude::*;

use super::sources::{describe_js, BlobFiles, SyncHandleSink};
use super::{grow_bounds, js_error, now_ms, to_js, Localizer, EMPTY_BOUNDS};
use crate::error::Error;
use crate::geo::georef::{Crs, FileSet, RegionOptions};
use crate::imagery::photo::{read_metadata, Limits};
use crate::pipeline::localize::footprint_short_side_m;
use crate::region::build::{build_bundle, plan_build, BuildOptions, BuildPlan, RegionInput};
use crate::region::tile_side::{auto_sides, AUTO_SIDES_WITHOUT_PHOTOS_M};

/// Largest photo read for its footprint, bytes (as the page accepts).
const MAX_PHOTO_BYTES: f64 = 64.0 * 1024.0 * 1024.0;

/// What the page asks of a build (JSON from JavaScript).
#[derive(Deserialize)]
struct RegionRequest {
    /// The region's name (tile names start with it).
    name: String,
    /// Tile sides, metres; absent: [`AUTO_SIDES_WITHOUT_PHOTOS_M`].
    sides_m: Option<Vec<f64>>,
    /// `EPSG:n` or `LOCAL` for files without (or with wrong) CRS tags.
    crs: Option<String>,
    /// Keypoints kept per tile (default [`BuildOptions::default`]'s).
    max_keypoints: Option<usize>,
}

/// What `planRegion` returns.
#[derive(Serialize)]
struct PlanInfo<'a> {
    #[serde(flatten)]
    plan: &'a BuildPlan,
    tiles: usize,
    estimated_bytes: u64,
    sides_m: &'a [f64],
    /// `[[south, west], [north, east]]` of the images; `None` in a local frame.
    bounds: Option<[[f64; 2]; 2]>,
}

/// What `buildRegion` returns.
#[derive(Serialize)]
struct BuiltInfo {
    tiles: usize,
    left_out: usize,
    bytes: u64,
}

/// The request, the dropped files and the build options of a call.
struct Request {
    req: RegionRequest,
    files: BlobFiles,
    options: RegionOptions,
    build: BuildOptions,
}

fn request(names: Vec<String>, files: &Array, options: JsValue) -> Result<Request, Error> {
    let req: RegionRequest = serde_wasm_bindgen::from_value(options)
        .map_err(|e| Error::bad_input("region options", e.to_string()))?;
    if req.name.trim().is_empty() {
        return Err(Error::bad_input("region name", "is empty"));
    }
    let crs_override = req.crs.as_deref().map(Crs::parse).transpose()?;
    let mut build = BuildOptions::default();
    if let Some(k) = req.max_keypoints {
        build.max_keypoints = k;
    }
    let files = BlobFiles::new("the dropped files", names, files)?;
    Ok(Request { req, files, options: RegionOptions { crs_override }, build })
}

impl Request {
    fn input(&self) -> RegionInput<'_> {
        RegionInput {
            name: self.req.name.trim().to_owned(),
            files: &self.files as &dyn FileSet,
            options: self.options,
            sides_m: self
                .req
                .sides_m
                .clone()
                .unwrap_or_else(|| AUTO_SIDES_WITHOUT_PHOTOS_M.to_vec()),
        }
    }
}

/// The lat/lon bounds of a plan's images (`None` when one is in a local frame).
fn plan_bounds(plan: &BuildPlan) -> Result<Option<[[f64; 2]; 2]>, Error> {
    let mut b = EMPTY_BOUNDS;
    for i in &plan.images {
        if i.georef.transform.crs == Crs::LocalMetric {
            return Ok(None);
        }
        grow_bounds(&mut b, &i.georef)?;
    }
    Ok((!plan.images.is_empty()).then_some(b))
}

impl Localizer {
    /// Plans and builds the region into `sink`; see [`Localizer::build_region`].
    fn build_into<W: std::io::Write + std::io::Seek + Positioned>(
        &self,
        names: Vec<String>,
        files: &Array,
        options: JsValue,
        sink: W,
        progress: &Function,
    ) -> Result<(W, BuiltInfo), JsError> {
        let r = request(names, files, options).map_err(|e| js_error(&e))?;
        let input = [r.input()];
        let plan = plan_build(&input, &r.build).map_err(|e| js_error(&e))?;
        let mut report = |p: &crate::region::build::BuildProgress| {
            let ev = to_js(p).map_err(|_| Error::internal("progress", "not serializable"))?;
            match progress.call1(&JsValue::NULL, &ev) {
                Ok(v) if v.as_bool() == Some(false) => {
                    Err(Error::bad_input("region build", "cancelled by the user"))
                }
                _ => Ok(()),
            }
        };
        let built = build_bundle(&self.extractor, &input, &plan, sink, &mut report)
            .map_err(|e| js_error(&e))?;
        let info =
            BuiltInfo { tiles: built.tiles, left_out: built.left_out, bytes: built.sink.at() };
        Ok((built.sink, info))
    }
}

/// A sink that knows how many bytes it holds.
trait Positioned {
    /// The position after the last byte written.
    fn at(&self) -> u64;
}

impl Positioned for SyncHandleSink {
    fn at(&self) -> u64 {
        self.position()
    }
}

impl Positioned for std::io::Cursor<Vec<u8>> {
    fn at(&self) -> u64 {
        self.position()
    }
}

#[wasm_bindgen]
impl Localizer {
    /// The tile sides for the photos `photos` (an array of `File`s, read
    /// for their metadata) and for photos already located whose footprints'
    /// short sides were `known_m` (metres; a report's `photo_gsd_m` × its
    /// photo's shorter side): the short side of their ground footprint
    /// ([`crate::region::tile_side`]), else several sides. Returns
    /// `{sides_m, basis, photos?, offered}`.
    #[wasm_bindgen(js_name = autoTileSides)]
    pub fn auto_tile_sides(&self, photos: &Array, known_m: Vec<f64>) -> Result<JsValue, JsError> {
        let offered = photos.length() as usize + known_m.len();
        let mut short = known_m;
        for p in photos.iter() {
            let Ok(blob) = p.dyn_into::<web_sys::Blob>() else { continue };
            if blob.size() > MAX_PHOTO_BYTES {
                continue;
            }
            let read = || -> Result<Vec<u8>, JsValue> {
                let bytes = web_sys::FileReaderSync::new()?.read_as_array_buffer(&blob)?;
                Ok(js_sys::Uint8Array::new(&bytes).to_vec())
            };
            let Ok(bytes) = read() else { continue };
            let md = read_metadata(&bytes, &Limits::default()).ok();
            if let Some(s) = md.as_ref().and_then(footprint_short_side_m) {
                short.push(s);
            }
        }
        to_js(&auto_sides(&short, offered))
    }

    /// What building the files `files` (named `names`: relative paths in the
    /// dropped folder) into a region as `options` says
    /// (`{name, sides_m?, crs?, max_keypoints?}`) would make, from the
    /// georeferences alone: `{images, skipped: [{region, file, reason}],
    /// tiling, tiles, estimated_bytes, sides_m, bounds}`.
    #[wasm_bindgen(js_name = planRegion)]
    pub fn plan_region(
        &self,
        names: Vec<String>,
        files: &Array,
        options: JsValue,
    ) -> Result<JsValue, JsError> {
        let r = request(names, files, options).map_err(|e| js_error(&e))?;
        let input = r.input();
        let plan = plan_build(std::slice::from_ref(&input), &r.build).map_err(|e| js_error(&e))?;
        let bounds = plan_bounds(&plan).map_err(|e| js_error(&e))?;
        to_js(&PlanInfo {
            plan: &plan,
            tiles: plan.tiles(),
            estimated_bytes: plan.estimated_bytes(self.extractor.model()),
            sides_m: &input.sides_m,
            bounds,
        })
    }

    /// Builds the region of [`Localizer::plan_region`]'s arguments into the
    /// Origin Private File System file behind `handle` (emptied first),
    /// calling `progress({done, total, written, image})` after every
    /// planned tile (returning `false` cancels). Returns `{tiles, left_out,
    /// bytes}`. On an error the file holds no usable bundle: the page deletes it.
    #[wasm_bindgen(js_name = buildRegion)]
    pub fn build_region(
        &self,
        names: Vec<String>,
        files: &Array,
        options: JsValue,
        handle: web_sys::FileSystemSyncAccessHandle,
        progress: &Function,
    ) -> Result<JsValue, JsError> {
        let sink = SyncHandleSink::new(handle)
            .map_err(|e| js_error(&Error::bad_input("browser storage", describe_js(e))))?;
        let (sink, info) = self.build_into(names, files, options, sink, progress)?;
        sink.flush_all().map_err(|e| js_error(&Error::io("browser storage", &e)))?;
        to_js(&info)
    }

    /// [`Localizer::build_region`] into memory: the bundle's bytes (for a
    /// browser window without an Origin Private File System, whose region
    /// lasts until the page is closed).
    #[wasm_bindgen(js_name = buildRegionBytes)]
    pub fn build_region_bytes(
        &self,
        names: Vec<String>,
        files: &Array,
        options: JsValue,
        progress: &Function,
    ) -> Result<Vec<u8>, JsError> {
        let sink = std::io::Cursor::new(Vec::new());
        let (sink, _) = self.build_into(names, files, options, sink, progress)?;
        Ok(sink.into_inner())
    }

    /// Milliseconds one tile's network pass takes here (one run on a grey
    /// tile): the page's estimate of a build's duration before it starts.
    #[wasm_bindgen(js_name = tileCostMs)]
    pub fn tile_cost_ms(&self) -> Result<f64, JsError> {
        let (w, h) = self.extractor.input_size();
        let tile = image::RgbImage::from_pixel(w, h, image::Rgb([128, 128, 128]));
        let t0 = now_ms();
        self.extractor.describe_tile(&tile, 0).map_err(|e| js_error(&e))?;
        Ok(now_ms() - t0)
    }
}

//! Building a region bundle from georeferenced imagery: the one code path of
//! `skyloc bundle` and of the page's build in its worker.
//!
//! A build has two steps:
//! 1. [`plan_build`] discovers each region's georeferenced images
//!    ([`discover_region`]) and counts the tiles every image gives at every
//!    side, from the georeferences alone (no pixel is decoded): what the user
//!    is shown before starting ([`BuildPlan::tiles`],
//!    [`BuildPlan::estimated_bytes`]), and files that cannot be used, each
//!    with why.
//! 2. [`build_bundle`] decodes one image at a time, describes its tiles and
//!    streams each into a [`BundleWriter`], reporting every tile to a
//!    progress callback that can cancel. Memory holds one decoded image (a
//!    large TIFF: one row of tiles of it, [`crate::region::window`]) and
//!    the index, never the bundle's blocks.
//!
//! The library reads no clock: the caller turns the progress into an ETA.

use std::io::{Seek, Write};

use crate::error::{Error, Result, ResultExt};
use crate::features::extractor::Extractor;
use crate::geo::georef::{
    discover_region, geotiff_nodata_reader, read_all, tiff_has_mask_image_reader, FileReader,
    FileSet, RegionOptions, TileGeoref,
};
use crate::region::bundle::{BundleWriter, ModelIdentity, TilingInfo};
use crate::region::reference::{
    decode_reference_image, describe_reference_tiles, masked_tiff_error, NoDataMask,
    ReferenceImage, MAX_REFERENCE_IMAGE_BYTES, NODATA_MARGIN_NET_PX,
};
use crate::region::tiling::{
    plan_tiles, TileRect, DEFAULT_TILE_SIDE_M, MAX_TILE_SIDE_M, MIN_TILE_SIDE_M,
};
use crate::region::window::Windows;

/// Largest reference image decoded whole, pixels (width × height, from its
/// georeference before decoding): 16 384 × 16 384. Decoded as RGB it takes
/// 768 MiB, within a browser worker's 4 GiB address space with room for the
/// network. A larger TIFF is read by window ([`WINDOW_ABOVE_PIXELS`]); other
/// larger rasters must be cut into several files first.
pub const MAX_REFERENCE_IMAGE_PIXELS: u64 = 16_384 * 16_384;

/// A TIFF of more pixels than this is read one row of tiles at a time
/// ([`crate::region::window`]) instead of whole: 4096 × 4096, 48 MiB as RGB.
/// The bundle is the same bytes either way.
pub const WINDOW_ABOVE_PIXELS: u64 = 4096 * 4096;

/// Largest TIFF read by window, pixels: 2¹⁶ × 2¹⁶ (a 13 km square at 0.2 m).
pub const MAX_WINDOWED_IMAGE_PIXELS: u64 = 1 << 32;

/// The first bytes of a TIFF (little / big endian) and of a BigTIFF.
const TIFF_MAGICS: [[u8; 4]; 4] = [*b"II*\0", *b"MM\0*", *b"II+\0", *b"MM\0+"];

/// Bytes of a tile's map JPEG assumed by [`BuildPlan::estimated_bytes`]
/// (the default region's tiles average about 14 KB at
/// [`crate::region::reference::DISPLAY_IMAGE_SIDE_PX`] and quality
/// [`crate::region::reference::DISPLAY_JPEG_QUALITY`]).
pub const ESTIMATED_MAP_IMAGE_BYTES: u64 = 16 * 1024;

/// One region of a build: a name and the files of its imagery.
pub struct RegionInput<'a> {
    /// The region's name (tile names start with it).
    pub name: String,
    /// Its files.
    pub files: &'a dyn FileSet,
    /// How its georeferences are read.
    pub options: RegionOptions,
    /// Ground sides its tiles are cut at, metres (several: a multi-scale region).
    pub sides_m: Vec<f64>,
}

/// Keypoints kept per tile by default. On the project's evaluations neither
/// 256 nor 1024 did as well (each lost a photo, `docs/compact.md`); a tile of
/// 512 keypoints takes 70 KiB of features.
pub const DEFAULT_TILE_KEYPOINTS: usize = 512;

/// How tiles are cut and described.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildOptions {
    /// Overlap of neighbouring tiles, fraction of the side.
    pub overlap: f64,
    /// Most keypoints kept per tile (0 = all).
    pub max_keypoints: usize,
    /// Largest reference image decoded whole, pixels.
    pub max_image_pixels: u64,
    /// A TIFF of more pixels is read by window ([`WINDOW_ABOVE_PIXELS`]; 0:
    /// every TIFF whose layout allows it).
    pub window_above_pixels: u64,
    /// Tiles described at once, one thread each (native; the WebAssembly
    /// build uses one). The bundle is the same bytes whatever the count.
    pub threads: usize,
    /// `Some((k, n))`: build only part `k` of `n` (0-based): the `k`-th of
    /// `n` equal runs of the planned tiles, in plan order. Merged in part
    /// order ([`crate::region::bundle::merge_into`]) the parts give the bytes
    /// of the whole build.
    pub shard: Option<(usize, usize)>,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            overlap: crate::region::tiling::DEFAULT_TILE_OVERLAP,
            max_keypoints: DEFAULT_TILE_KEYPOINTS,
            max_image_pixels: MAX_REFERENCE_IMAGE_PIXELS,
            window_above_pixels: WINDOW_ABOVE_PIXELS,
            threads: 1,
            shard: None,
        }
    }
}

/// One image of a plan.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PlannedImage {
    /// Index of its region in the build's inputs.
    pub region: usize,
    /// Its file name in the region's [`FileSet`].
    pub file: String,
    /// Its georeference.
    #[serde(skip)]
    pub georef: TileGeoref,
    /// Tiles it gives over all its region's sides (an upper bound: tiles
    /// mostly without data are left out when the pixels are read).
    pub tiles: usize,
    /// The same per side, in the order of the region's sides.
    pub per_side: Vec<usize>,
}

/// A file that a build does not use, and why.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SkippedFile {
    /// Its region's name.
    pub region: String,
    /// Its file name.
    pub file: String,
    /// Why, in words.
    pub reason: String,
}

/// What a build will do ([`plan_build`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BuildPlan {
    /// The images to cut, region by region.
    pub images: Vec<PlannedImage>,
    /// Files not used.
    pub skipped: Vec<SkippedFile>,
    /// The bundle's tiling record.
    pub tiling: TilingInfo,
    /// Largest reference image decoded whole, pixels ([`BuildOptions::max_image_pixels`]).
    pub max_image_pixels: u64,
    /// A TIFF of more pixels is read by window ([`BuildOptions::window_above_pixels`]).
    pub window_above_pixels: u64,
    /// Tiles described at once ([`BuildOptions::threads`]).
    #[serde(skip)]
    pub threads: usize,
    /// The part built ([`BuildOptions::shard`]).
    pub shard: Option<(usize, usize)>,
}

impl BuildPlan {
    /// Tiles planned (an upper bound, see [`PlannedImage::tiles`]).
    pub fn tiles(&self) -> usize {
        self.images.iter().map(|i| i.tiles).sum()
    }

    /// The planned tiles (indices in plan order) this build makes: all, or
    /// its part's run ([`BuildOptions::shard`]).
    pub fn tile_range(&self) -> std::ops::Range<usize> {
        let t = self.tiles();
        match self.shard {
            Some((k, n)) if n > 0 => k * t / n..(k + 1) * t / n,
            _ => 0..t,
        }
    }

    /// The bundle's size for `model`'s features, bytes, estimated: per tile,
    /// [`TilingInfo::max_keypoints`] keypoints (position, score, `i8`
    /// descriptor), the global descriptor, a map JPEG of
    /// [`ESTIMATED_MAP_IMAGE_BYTES`] and its index record.
    pub fn estimated_bytes(&self, model: &ModelIdentity) -> u64 {
        let kp = self.tiling.max_keypoints.max(1) as u64;
        let per_tile = kp * (12 + model.descriptor_dim as u64)
            + 4 * model.global_dim as u64
            + ESTIMATED_MAP_IMAGE_BYTES
            + 256;
        per_tile * self.tiles() as u64
    }
}

/// Checks a side: within [`MIN_TILE_SIDE_M`] ..= [`MAX_TILE_SIDE_M`].
fn check_side(region: &str, side: f64) -> Result<()> {
    if (MIN_TILE_SIDE_M..=MAX_TILE_SIDE_M).contains(&side) {
        return Ok(());
    }
    Err(Error::bad_input(
        format!("region {region}: tile side"),
        format!("{side} m is outside {MIN_TILE_SIDE_M} ..= {MAX_TILE_SIDE_M} m"),
    ))
}

/// The bundle's tiling record: [`DEFAULT_TILE_SIDE_M`] and each region
/// cut at other sides listed with them.
fn tiling_of(regions: &[RegionInput], opts: &BuildOptions) -> TilingInfo {
    let mut tiling = TilingInfo::new(DEFAULT_TILE_SIDE_M, opts.overlap, opts.max_keypoints);
    for r in regions.iter().filter(|r| r.sides_m != [DEFAULT_TILE_SIDE_M]) {
        tiling.region_sides_m.insert(r.name.clone(), r.sides_m.clone());
    }
    tiling
}

/// Discovers every region's images and counts their tiles (see the module docs).
///
/// # Errors
/// A region without sides or with a side out of range, two regions of one
/// name, a region whose files hold no georeferenced image (discovery's
/// errors, naming the file), a georeference unusable for tiling.
pub fn plan_build(regions: &[RegionInput], opts: &BuildOptions) -> Result<BuildPlan> {
    if let Some((k, n)) = opts.shard.filter(|&(k, n)| n == 0 || k >= n) {
        return Err(Error::bad_input("shard", format!("part {} of {n} does not exist", k + 1)));
    }
    let mut images = Vec::new();
    let mut skipped = Vec::new();
    for (ri, r) in regions.iter().enumerate() {
        if regions[..ri].iter().any(|o| o.name == r.name) {
            return Err(Error::bad_input("regions", format!("{:?} is given twice", r.name)));
        }
        if r.sides_m.is_empty() {
            return Err(Error::bad_input(format!("region {}", r.name), "no tile side"));
        }
        r.sides_m.iter().try_for_each(|&s| check_side(&r.name, s))?;
        let found = discover_region(r.files, &r.options)?;
        for (file, reason) in found.skipped {
            skipped.push(SkippedFile { region: r.name.clone(), file, reason });
        }
        for (file, georef) in found.tiles {
            let gsd = georef.ground_sample_distance_m().context(r.files.shown(&file))?;
            let mut per_side = Vec::with_capacity(r.sides_m.len());
            for &side in &r.sides_m {
                per_side.push(
                    plan_tiles((georef.width, georef.height), gsd, side, opts.overlap)?.len(),
                );
            }
            images.push(PlannedImage {
                region: ri,
                file,
                georef,
                tiles: per_side.iter().sum(),
                per_side,
            });
        }
    }
    Ok(BuildPlan {
        images,
        skipped,
        tiling: tiling_of(regions, opts),
        max_image_pixels: opts.max_image_pixels,
        window_above_pixels: opts.window_above_pixels,
        threads: opts.threads,
        shard: opts.shard,
    })
}

/// Where a build is, after each planned tile.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BuildProgress {
    /// Planned tiles done (written or left out).
    pub done: usize,
    /// Tiles planned ([`BuildPlan::tiles`]).
    pub total: usize,
    /// Tiles written so far.
    pub written: usize,
    /// The image being cut (its file name).
    pub image: String,
}

/// What [`build_bundle`] wrote.
#[derive(Debug)]
pub struct BuiltBundle<W> {
    /// The sink, after the bundle's last byte.
    pub sink: W,
    /// Tiles written.
    pub tiles: usize,
    /// Planned tiles left out for their share of pixels without data.
    pub left_out: usize,
}

/// Builds the bundle of `plan` (made by [`plan_build`] from the same
/// `regions` and `opts`) into `sink`, calling `progress` after every
/// planned tile of [`BuildPlan::tile_range`]; an error it returns (a cancel)
/// stops the build and is returned. Images with no tile in the range are
/// not read.
///
/// # Errors
/// An image over [`BuildOptions::max_image_pixels`] or
/// [`MAX_REFERENCE_IMAGE_BYTES`] ([`Error::LimitExceeded`], before decoding),
/// undecodable pixels or one whose size differs from its georeference
/// ([`Error::BadInput`], naming the file), the same imagery twice
/// ([`BundleWriter::add_tile`]), no tile at all, network and sink errors,
/// `progress`'s errors. The sink then holds no usable bundle.
pub fn build_bundle<W: Write + Seek>(
    extractor: &Extractor,
    regions: &[RegionInput],
    plan: &BuildPlan,
    sink: W,
    progress: &mut dyn FnMut(&BuildProgress) -> Result<()>,
) -> Result<BuiltBundle<W>> {
    let range = plan.tile_range();
    let mut run = Run {
        writer: BundleWriter::new(sink, extractor.model(), &plan.tiling)?,
        at: BuildProgress { done: 0, total: range.len(), written: 0, image: String::new() },
        left_out: 0,
        progress,
    };
    let mut first = 0;
    for planned in &plan.images {
        let region = regions
            .get(planned.region)
            .ok_or_else(|| Error::internal("build", "the plan names a region not given"))?;
        // Each side's tiles of this image that fall in the range, as indices within its cut.
        let mut cuts = Vec::with_capacity(planned.per_side.len());
        for (&side, &n) in region.sides_m.iter().zip(&planned.per_side) {
            let clamp = |i: usize| i.clamp(first, first + n) - first;
            cuts.push((side, clamp(range.start)..clamp(range.end)));
            first += n;
        }
        if cuts.iter().all(|(_, r)| r.is_empty()) {
            continue;
        }
        run.at.image.clone_from(&planned.file);
        let cuts = cuts.into_iter().filter(|(_, r)| !r.is_empty());
        if let Some((mut windows, nodata_value)) = windows_of(region, planned, plan)? {
            for (side, only) in cuts {
                let stem = tile_stem(&planned.file, side, region.sides_m.len());
                let tiling = TilingInfo { tile_side_m: side, ..plan.tiling.clone() };
                let image = Windowed { windows: &mut windows, nodata_value, planned, extractor };
                run.cut_by_rows(image, &region.name, &stem, &tiling, plan.threads, only)?
                    .with_context(|| region.files.shown(&planned.file))?;
            }
            continue;
        }
        let (image, nodata) = load_image(region, planned, plan)?;
        for (side, only) in cuts {
            let stem = tile_stem(&planned.file, side, region.sides_m.len());
            let source = ReferenceImage::whole(
                &image,
                nodata.as_ref(),
                &planned.georef,
                &region.name,
                &stem,
            );
            let tiling = TilingInfo { tile_side_m: side, ..plan.tiling.clone() };
            run.cut(extractor, &source, &tiling, plan.threads, only)?
                .with_context(|| region.files.shown(&planned.file))?;
        }
    }
    if run.at.written == 0 && plan.shard.is_none() {
        return Err(Error::bad_input(
            "region build",
            "no tile to write: every planned tile is mostly without data",
        ));
    }
    let (tiles, left_out) = (run.at.written, run.left_out);
    Ok(BuiltBundle { sink: run.writer.finish()?, tiles, left_out })
}

/// The decoded pixels and no-data mask of a planned image, its limits checked first.
fn load_image(
    region: &RegionInput,
    planned: &PlannedImage,
    plan: &BuildPlan,
) -> Result<(image::RgbImage, Option<crate::region::reference::NoDataMask>)> {
    let shown = region.files.shown(&planned.file);
    let pixels = u64::from(planned.georef.width) * u64::from(planned.georef.height);
    if pixels > plan.max_image_pixels {
        let what = format!("{shown}: reference image pixels");
        return Err(Error::limit(what, plan.max_image_pixels, pixels));
    }
    let bytes =
        read_all(region.files, &planned.file, MAX_REFERENCE_IMAGE_BYTES, "reference image")?;
    decode_reference_image(&bytes, &shown)
}

/// The window reader of a planned image read by window: a TIFF of more
/// than [`BuildPlan::window_above_pixels`] pixels in a layout [`Windows`]
/// reads, with its lossless no-data value; `None` for an image decoded whole.
fn windows_of<'f>(
    region: &RegionInput<'f>,
    planned: &PlannedImage,
    plan: &BuildPlan,
) -> Result<Option<(Windows<Buffered<'f>>, Option<f64>)>> {
    let (files, name) = (region.files, planned.file.as_str());
    let pixels = u64::from(planned.georef.width) * u64::from(planned.georef.height);
    if pixels <= plan.window_above_pixels || files.size(name)? < 8 {
        return Ok(None);
    }
    let mut magic = [0u8; 4];
    files.read_at(name, 0, &mut magic)?;
    if !TIFF_MAGICS.contains(&magic) {
        return Ok(None);
    }
    let shown = files.shown(name);
    if tiff_has_mask_image_reader(FileReader::open(files, name)?).context(&shown)? {
        return Err(masked_tiff_error(&shown));
    }
    let nodata = geotiff_nodata_reader(FileReader::open(files, name)?).context(&shown)?;
    let reader =
        std::io::BufReader::with_capacity(WINDOW_READ_BUFFER, FileReader::open(files, name)?);
    let Some(windows) = Windows::open(reader, &shown)? else {
        return Ok(None);
    };
    if windows.dimensions() != (planned.georef.width, planned.georef.height) {
        return Err(Error::bad_input(shown, "image size differs from its georeference"));
    }
    if pixels > MAX_WINDOWED_IMAGE_PIXELS {
        let what = format!("{shown}: reference image pixels");
        return Err(Error::limit(what, MAX_WINDOWED_IMAGE_PIXELS, pixels));
    }
    Ok(Some((windows, nodata.filter(|n| !n.lossy).map(|n| n.value))))
}

/// Bytes read at once from a windowed TIFF: its tags come in many small reads
/// (each a `Blob` slice in the page), its chunks in one read each.
const WINDOW_READ_BUFFER: usize = 64 * 1024;

/// A windowed TIFF's reader.
type Buffered<'f> = std::io::BufReader<FileReader<'f>>;

/// A planned image read by window, for [`Run::cut_by_rows`].
struct Windowed<'w, 'f> {
    windows: &'w mut Windows<Buffered<'f>>,
    nodata_value: Option<f64>,
    planned: &'w PlannedImage,
    extractor: &'w Extractor,
}

/// Runs of `rects` (indices `only` of them) that share a row: `(start, end)`.
fn rows_of(rects: &[TileRect], only: std::ops::Range<usize>) -> Vec<std::ops::Range<usize>> {
    let mut rows: Vec<std::ops::Range<usize>> = Vec::new();
    for i in only {
        match rows.last_mut() {
            Some(r) if rects[r.start].y0 == rects[i].y0 => r.end = i + 1,
            _ => rows.push(i..i + 1),
        }
    }
    rows
}

/// The stem naming an image's tiles: its file stem, with the side in a
/// region cut at several sides.
fn tile_stem(file: &str, side: f64, sides: usize) -> String {
    let name = file.rsplit('/').next().unwrap_or(file);
    let stem = name.rsplit_once('.').map_or(name, |(s, _)| s);
    if sides > 1 {
        format!("{stem}-{side}m")
    } else {
        stem.to_owned()
    }
}

/// A build under way: the writer, the progress and its callback.
struct Run<'p, W: Write + Seek> {
    writer: BundleWriter<W>,
    at: BuildProgress,
    left_out: usize,
    progress: &'p mut dyn FnMut(&BuildProgress) -> Result<()>,
}

impl<W: Write + Seek> Run<'_, W> {
    /// [`Run::cut`] of the tiles `only` of a windowed image, one row of
    /// tiles at a time: each row's pixels (with the no-data margin above and
    /// below, so that keypoints are kept or dropped as from the whole image)
    /// decoded, cut, and dropped before the next.
    fn cut_by_rows(
        &mut self,
        image: Windowed,
        region: &str,
        stem: &str,
        tiling: &TilingInfo,
        threads: usize,
        only: std::ops::Range<usize>,
    ) -> Result<Result<()>> {
        let Windowed { windows, nodata_value, planned, extractor } = image;
        let georef = &planned.georef;
        let (w, h) = (georef.width, georef.height);
        let planned_rects = georef
            .ground_sample_distance_m()
            .and_then(|gsd| plan_tiles((w, h), gsd, tiling.tile_side_m, tiling.overlap));
        let rects = match planned_rects {
            Ok(r) => r,
            Err(e) => return Ok(Err(e)),
        };
        let input_px = f64::from(extractor.input_size().0.max(1));
        for row in rows_of(&rects, only.start.min(rects.len())..only.end.min(rects.len())) {
            let (top, bottom) = row.clone().fold((u32::MAX, 0), |(t, b), i| {
                (t.min(rects[i].y0), b.max(rects[i].y0 + rects[i].height))
            });
            let side = rects[row.start].width.max(rects[row.start].height);
            let margin = (NODATA_MARGIN_NET_PX * f64::from(side) / input_px).ceil() as u32 + 2;
            let band = match windows.rows(top.saturating_sub(margin), (bottom + margin).min(h)) {
                Ok(b) => b,
                Err(e) => return Ok(Err(e)),
            };
            let nodata = NoDataMask::of_image(&band, nodata_value);
            let rgb = band.into_rgb8();
            let source = ReferenceImage {
                origin: [0, top.saturating_sub(margin)],
                ..ReferenceImage::whole(&rgb, nodata.as_ref(), georef, region, stem)
            };
            if let Err(e) = self.cut(extractor, &source, tiling, threads, row)? {
                return Ok(Err(e));
            }
        }
        Ok(Ok(()))
    }

    /// Writes the tiles `only` (indices within the cut) of `source` at
    /// `tiling`. The outer error is the output's or the progress callback's
    /// (not the image's); the inner one is the cut's, for the caller to name.
    fn cut(
        &mut self,
        extractor: &Extractor,
        source: &ReferenceImage,
        tiling: &TilingInfo,
        threads: usize,
        only: std::ops::Range<usize>,
    ) -> Result<Result<()>> {
        let mut outside: Option<Error> = None;
        let cut =
            describe_reference_tiles(extractor, source, tiling, threads, Some(only), &mut |tile| {
                let step = match tile {
                    Some(t) => self.writer.add_tile(&t).map(|_| self.at.written += 1),
                    None => {
                        self.left_out += 1;
                        Ok(())
                    }
                };
                self.at.done += 1;
                if let Err(e) = step.and_then(|()| (self.progress)(&self.at)) {
                    outside = Some(e);
                    return Err(Error::internal("region build", "stopped"));
                }
                Ok(())
            });
        match outside {
            Some(e) => Err(e),
            None => Ok(cut),
        }
    }
}

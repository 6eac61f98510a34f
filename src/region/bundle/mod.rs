//! The region bundle: one versioned file holding everything the pipeline needs
//! about a region — tile georeferences, precomputed global descriptors and
//! local features, and the tile images the map shows.
//!
//! A [`Bundle`] is an *opened* bundle. Opening reads the file's header and
//! its index (every tile's georeference, network GSD and global descriptor,
//! and where its blocks lie) and checks them; a tile's local features
//! ([`Bundle::features`]) and its map image ([`Bundle::image`]) are read from
//! the [`ByteSource`] when first asked for, checked against their own
//! checksum, and the features are kept in a least-recently-used cache of
//! bounded bytes ([`BundleLimits::cache_bytes`]). Retrieval needs only the
//! index; the rerank reads the few tiles retrieval ranks first. So opening a
//! region of 10⁵ tiles costs its index (~50 MB of `f16` global descriptors
//! at `G` = 256), not the gigabytes of its local features.
//!
//! [`write_bundle`] and the streaming [`BundleWriter`] write format version
//! [`FORMAT_VERSION`] (2). Version 1 files ([`v1`]: one blob, read, hashed and
//! decoded whole) still open, and [`upgrade_v1`] rewrites one as version 2
//! with the same stored values.
//!
//! # Format version 2
//!
//! All integers and floats little-endian. Offsets count from the bundle's
//! first byte. The layout follows PMTiles: a fixed header, the tiles' blocks
//! in the order the tiles arrive, then the index, so the writer is one
//! streaming pass that seeks back once to fill in the header.
//!
//! | bytes | content |
//! |---|---|
//! | 64 | header |
//! | `blocks_len` | blocks: per tile, its *features block* then its *image block* |
//! | `index_len` | index |
//!
//! **Header** (64 bytes at offset 0):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | `[u8; 8]` | magic [`MAGIC`] `SKYLOCB\0` |
//! | 8 | `u32` | format version, 2 |
//! | 12 | `u32` | flags, 0 (a reader refuses flags it does not know) |
//! | 16 | `u64` | `index_offset` |
//! | 24 | `u64` | `index_len` |
//! | 32 | `u32` | CRC-32 of the index bytes |
//! | 36 | `u64` | `blocks_offset` (64) |
//! | 44 | `u64` | `blocks_len`; `blocks_offset + blocks_len = index_offset` |
//! | 52 | `[u8; 8]` | reserved, 0 |
//! | 60 | `u32` | CRC-32 of header bytes 0..60 |
//!
//! The index ends the file: `index_offset + index_len` is the file's length,
//! so a file cut short (a download stopped early) is refused at open.
//!
//! **Features block** of a tile with `n` keypoints, `12n + n·D` bytes: keypoints
//! `f32 × 2n` (x, y in the tile image's pixels, crate convention), scores
//! `f32 × n`, descriptors `i8 × n·D` (`round(127·d)`, row-major). **Image
//! block**: the display JPEG or PNG bytes, covering exactly the tile's extent
//! at any resolution (keypoints refer to the georeference's pixels).
//!
//! **Index**:
//!
//! | bytes | content |
//! |---|---|
//! | 4 | `u32` JSON length `J` |
//! | `J` | UTF-8 JSON ([`v2::IndexJson`]): `format` (`"skyloc-bundle"`), `model` ([`ModelIdentity`]), `regions`, `tiling` ([`TilingInfo`]), `tiles` (count `T`), `record_bytes` (128), `names_bytes`, `codings` (`{"keypoints": "f32", "scores": "f32", "descriptors": "i8", "global": "f32"` or `"f16"}`) |
//! | `128 T` | tile table: one fixed-size record per tile, tile ids are record indices |
//! | `names_bytes` | names: the tiles' names, UTF-8, concatenated |
//! | `T·G·w` | global descriptor matrix, row per tile: `f32` (`w` = 4) or `f16` (`w` = 2) |
//!
//! **Tile record** (128 bytes):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | `u32` | EPSG code of the georeference's CRS, 0 for `LOCAL` |
//! | 4 | `u32` | width, pixels |
//! | 8 | `u32` | height, pixels |
//! | 12 | `u32` | region: index into the JSON's `regions` |
//! | 16 | `f64 × 4` | origin x, origin y, pixel width, pixel height ([`GeoTransform`](crate::geo::georef::GeoTransform)) |
//! | 48 | `f64` | `network_gsd_m` |
//! | 56 | `u32` | keypoint count `n` |
//! | 60 | `u32` | image MIME code: 1 `image/jpeg`, 2 `image/png` |
//! | 64 | `u64` | name offset in the names table |
//! | 72 | `u32` | name length, bytes |
//! | 76 | `u32` | CRC-32 of the features block |
//! | 80 | `u64 × 2` | features block offset, length |
//! | 96 | `u64 × 2` | image block offset, length |
//! | 112 | `u32` | CRC-32 of the image block |
//! | 116 | `[u8; 12]` | reserved, 0 |
//!
//! The reasons for this layout are in `docs/design.md` ("The region bundle file").
//!
//! The bundle names the model its features were computed with (SHA-256 of the
//! ONNX bytes); [`Bundle::check_model`] rejects a bundle made with another
//! model, since descriptors of different models are not comparable. The same
//! imagery twice is refused ([`check_no_repeated_tile`]): by the writer, and
//! at open among tiles with identical georeferences.

pub mod cache;
mod merge;
pub mod source;
mod union;
pub mod v1;
pub mod v2;

pub use cache::CacheStats;
pub use merge::merge_into;
#[cfg(not(target_arch = "wasm32"))]
pub use source::FileSource;
pub use source::{ByteSource, Counting};
pub use v1::seal;
pub use v2::BundleWriter;

use crate::error::{Error, Result, ResultExt};
use crate::geo::georef::TileGeoref;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The first eight bytes of every bundle.
pub const MAGIC: [u8; 8] = *b"SKYLOCB\0";

/// The bundle format version this build writes (it reads versions 1 and 2).
pub const FORMAT_VERSION: u32 = v2::VERSION;

/// Scale of the `i8` descriptor quantization: `q = round(127·d)`.
pub const DESCRIPTOR_QUANT_SCALE: f32 = 127.0;

/// The `format` field of the bundle's JSON.
const FORMAT_NAME: &str = "skyloc-bundle";

/// Limits applied when reading an untrusted bundle, and the cache's budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BundleLimits {
    /// Largest version-1 bundle accepted, bytes (version 1 is read whole;
    /// a version-2 file is never read whole and has no size limit).
    pub max_bytes: u64,
    /// Largest JSON header (version 1) or index JSON (version 2), bytes.
    pub max_header_bytes: u64,
    /// Largest version-2 index (JSON, tile table, names, global matrix), bytes.
    pub max_index_bytes: u64,
    /// Most tiles.
    pub max_tiles: u64,
    /// Most keypoints in one tile.
    pub max_keypoints_per_tile: u64,
    /// Largest descriptor dimension (local or global).
    pub max_descriptor_dim: u64,
    /// Bytes of decoded tile features an opened bundle keeps cached
    /// ([`Bundle::features`]); 0 keeps none.
    pub cache_bytes: u64,
}

/// Default [`BundleLimits::max_bytes`]: 1 GiB. A version-1 bundle is read
/// whole into memory; a tile of 1024 keypoints with its map image takes about
/// 165 kB (Brighton's), so this holds some 6500 of them.
pub const DEFAULT_MAX_BUNDLE_BYTES: u64 = 1 << 30;

/// Default [`BundleLimits::max_header_bytes`]: 64 MiB of JSON.
pub const DEFAULT_MAX_HEADER_BYTES: u64 = 64 << 20;

/// Default [`BundleLimits::max_index_bytes`]: 512 MiB, the index of some
/// 800 000 tiles with 256-D f16 global descriptors (10⁵ tiles take ~67 MB, and
/// ~118 MB in `f32`).
pub const DEFAULT_MAX_INDEX_BYTES: u64 = 512 << 20;

/// Default [`BundleLimits::max_tiles`]: ten million tiles, a country at
/// 100 m tiles; memory is bounded by the index, not by this.
pub const DEFAULT_MAX_TILES: u64 = 10_000_000;

/// Default [`BundleLimits::max_keypoints_per_tile`]: 16 384 keypoints, 16
/// times the 1024 `skyloc bundle` keeps by default; more only slow matching.
pub const DEFAULT_MAX_KEYPOINTS_PER_TILE: u64 = 16_384;

/// Default [`BundleLimits::max_descriptor_dim`]: 4096 values, 16 times the
/// shipped model's 256-D global descriptor (its local ones are 128-D).
pub const DEFAULT_MAX_DESCRIPTOR_DIM: u64 = 4096;

/// Default [`BundleLimits::cache_bytes`]: 256 MiB of decoded tile features,
/// about 1600 tiles of 1024 keypoints, more than one photo's candidates at
/// every scale level.
pub const DEFAULT_CACHE_BYTES: u64 = 256 << 20;

impl Default for BundleLimits {
    fn default() -> Self {
        BundleLimits {
            max_bytes: DEFAULT_MAX_BUNDLE_BYTES,
            max_header_bytes: DEFAULT_MAX_HEADER_BYTES,
            max_index_bytes: DEFAULT_MAX_INDEX_BYTES,
            max_tiles: DEFAULT_MAX_TILES,
            max_keypoints_per_tile: DEFAULT_MAX_KEYPOINTS_PER_TILE,
            max_descriptor_dim: DEFAULT_MAX_DESCRIPTOR_DIM,
            cache_bytes: DEFAULT_CACHE_BYTES,
        }
    }
}

/// Which model computed a bundle's features.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ModelIdentity {
    /// Lower-case hex SHA-256 of the ONNX file's bytes.
    pub sha256: String,
    /// A human-readable name (the file's stem).
    pub name: String,
    /// Network input `(W, H)` in pixels.
    pub input_size: (u32, u32),
    /// Local descriptor dimension `D`.
    pub descriptor_dim: usize,
    /// Global descriptor dimension `G`.
    pub global_dim: usize,
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// How a bundle's tiles were cut from the region imagery.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TilingInfo {
    /// Target ground side of a square tile, metres.
    pub tile_side_m: f64,
    /// Overlap of neighbouring tiles, fraction of the side.
    pub overlap: f64,
    /// Most keypoints kept per tile.
    pub max_keypoints: usize,
    /// Regions cut at other sides than `tile_side_m` (metres; several sides
    /// make the region multi-scale). Absent in bundles that use one side.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub region_sides_m: BTreeMap<String, Vec<f64>>,
}

impl TilingInfo {
    /// One side for every region.
    pub fn new(tile_side_m: f64, overlap: f64, max_keypoints: usize) -> TilingInfo {
        TilingInfo { tile_side_m, overlap, max_keypoints, region_sides_m: BTreeMap::new() }
    }
}

/// Everything about one tile handed to the writer ([`write_bundle`],
/// [`BundleWriter::add_tile`]), in memory; its on-disk form is a
/// [`v2::OnDiskRecord`] and its blocks, and an opened bundle's is a [`TileEntry`].
#[derive(Clone, Debug, PartialEq)]
pub struct TileInput {
    /// Region name.
    pub region: String,
    /// Georeference of the tile image.
    pub georef: TileGeoref,
    /// See [`TileEntry::network_gsd_m`].
    pub network_gsd_m: f64,
    /// Global descriptor, `G` values.
    pub global: Vec<f32>,
    /// Keypoints in the tile image's pixels.
    pub keypoints: Vec<[f64; 2]>,
    /// One score per keypoint.
    pub scores: Vec<f32>,
    /// Unit descriptors, `n·D` values row-major.
    pub descriptors: Vec<f32>,
    /// Encoded tile image.
    pub image: Vec<u8>,
    /// Its MIME type: `image/jpeg` or `image/png`.
    pub image_mime: String,
}

/// A loaded tile: what an opened bundle knows about it without reading its blocks.
#[derive(Clone, Debug, PartialEq)]
pub struct TileEntry {
    /// Region the tile belongs to (the source folder's name).
    pub region: String,
    /// The tile's georeference; keypoints are in its `width × height` pixels.
    pub georef: TileGeoref,
    /// Ground metres per network-input pixel when the tile is fed whole to the
    /// network (the scale query photos are brought to).
    pub network_gsd_m: f64,
    /// Number of keypoints `n`.
    pub keypoints: usize,
    /// MIME type of the image bytes (`image/jpeg` or `image/png`). The image
    /// is a display rendering covering exactly the tile's extent, at any
    /// resolution (keypoints refer to `georef`'s pixels, not to it).
    pub image_mime: String,
}

/// One tile's local features, as decoded from its features block.
#[derive(Clone, Debug, PartialEq)]
pub struct TileFeatures {
    /// Keypoints in the tile image's pixels.
    pub keypoints: Vec<[f64; 2]>,
    /// Scores, one per keypoint.
    pub scores: Vec<f32>,
    /// Dequantized, renormalized unit descriptors, `n·D` values row-major.
    pub descriptors: Vec<f32>,
}

impl TileFeatures {
    /// Bytes these features occupy in memory (what they cost the cache).
    pub fn heap_bytes(&self) -> u64 {
        (std::mem::size_of::<TileFeatures>()
            + self.keypoints.len() * std::mem::size_of::<[f64; 2]>()
            + (self.scores.len() + self.descriptors.len()) * std::mem::size_of::<f32>())
            as u64
    }
}

/// How global descriptors are stored in a version-2 index.
///
/// Half precision is the default: the descriptors are unit vectors, so f16's
/// 11-bit significand keeps every retrieval score within about 1e-3, and on
/// the project's evaluations every fix (status, position, inliers) and every
/// recall figure came out identical to `f32`'s, while the index, which a page
/// downloads before its first photo, shrinks from 1 152 to 640 bytes a tile
/// (`docs/compact.md`). The local features stay `i8` at 512 keypoints: every
/// smaller coding measured there lost a photo.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum GlobalCoding {
    /// IEEE single precision, 4 bytes a value.
    F32,
    /// IEEE half precision, 2 bytes a value, widened to `f32` on load (the
    /// default).
    #[default]
    F16,
}

impl GlobalCoding {
    /// The coding's name in the index JSON.
    pub fn name(self) -> &'static str {
        match self {
            GlobalCoding::F32 => "f32",
            GlobalCoding::F16 => "f16",
        }
    }

    /// Bytes per stored value.
    pub fn value_bytes(self) -> usize {
        match self {
            GlobalCoding::F32 => 4,
            GlobalCoding::F16 => 2,
        }
    }

    fn from_name(name: &str) -> Option<GlobalCoding> {
        [GlobalCoding::F32, GlobalCoding::F16].into_iter().find(|c| c.name() == name)
    }
}

/// Serializes tiles into version-2 bundle bytes ([`BundleWriter`] into memory).
///
/// Errors ([`Error::BadInput`]): a tile whose descriptor counts disagree with
/// its keypoints or with `model`'s dimensions, non-finite values, an invalid
/// georeference, the same imagery twice; [`Error::Unsupported`] for an image
/// type other than JPEG or PNG.
pub fn write_bundle(
    model: &ModelIdentity,
    tiling: &TilingInfo,
    tiles: &[TileInput],
) -> Result<Vec<u8>> {
    let mut w = BundleWriter::new(std::io::Cursor::new(Vec::new()), model, tiling)?;
    for t in tiles {
        w.add_tile(t)?;
    }
    Ok(w.finish()?.into_inner())
}

/// Rewrites version-1 bundle bytes as version 2 with the same stored values
/// (the quantized descriptors are copied, not requantized; the global
/// descriptors stay `f32`).
///
/// Errors: those of opening the version-1 bundle (it is checked whole first).
pub fn upgrade_v1(bytes: &[u8]) -> Result<Vec<u8>> {
    Ok(upgrade_v1_into(bytes, std::io::Cursor::new(Vec::new()))?.into_inner())
}

/// [`upgrade_v1`] streaming into `sink` (a file, natively); returns the sink.
pub fn upgrade_v1_into<W: std::io::Write + std::io::Seek>(bytes: &[u8], sink: W) -> Result<W> {
    // The bytes are already in memory: the size limit for reading untrusted
    // version-1 files does not apply.
    let limits = BundleLimits { max_bytes: u64::MAX, ..BundleLimits::default() };
    let (header, payload) = v1::split(bytes, &limits).context("region bundle (version 1)")?;
    let loaded = v1::load(header, payload, &limits).context("region bundle (version 1)")?;
    let h = &loaded.header;
    let (d, g) = (h.model.descriptor_dim, h.model.global_dim);
    let mut w = BundleWriter::new(sink, &h.model, &h.tiling)?.global_coding(GlobalCoding::F32);
    for (id, e) in h.tiles.iter().enumerate() {
        let (global, block, image) = v1::raw_sections(payload, e, d, g)
            .with_context(|| format!("region bundle (version 1): tile {id}"))?;
        w.add_encoded(v2::Encoded {
            region: &e.region,
            georef: &e.georef,
            network_gsd_m: e.network_gsd_m,
            global: f32s(global),
            keypoints: e.keypoints,
            block,
            image,
            image_mime: &e.image_mime,
        })?;
    }
    w.finish()
}

/// An opened region bundle: its index in memory, its tiles' blocks read on
/// demand (see the module docs). Cloning shares the byte source and the cache.
#[derive(Clone)]
pub struct Bundle {
    version: u32,
    model: ModelIdentity,
    regions: Vec<String>,
    tiling: TilingInfo,
    global_coding: GlobalCoding,
    /// Shared by clones (the page's active set, a localizer): a 10⁵-tile
    /// index is tens of MiB, its globals 98 MiB at 256-D.
    entries: Arc<Vec<TileEntry>>,
    /// `len() × G`, row-major; shared by clones.
    globals: Arc<Vec<f32>>,
    store: Store,
}

/// Where a bundle's features and images are.
#[derive(Clone)]
enum Store {
    /// Version 1: decoded whole at open.
    Loaded { features: Vec<Arc<TileFeatures>>, images: Arc<Vec<Vec<u8>>> },
    /// Version 2: blocks read on demand.
    Blocks(Arc<v2::Blocks>),
    /// Several bundles read as one ([`Bundle::union`]).
    Union(Arc<union::Parts>),
}

impl std::fmt::Debug for Bundle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bundle")
            .field("version", &self.version)
            .field("model", &self.model.name)
            .field("regions", &self.regions)
            .field("tiles", &self.entries.len())
            .field("global_coding", &self.global_coding)
            .finish_non_exhaustive()
    }
}

/// The format version of a bundle whose first bytes are `head` (at least the
/// first 12 when the file has them) and whose length is `len`.
fn sniff_version(head: &[u8], len: u64) -> Result<u32> {
    let m = head.len().min(MAGIC.len());
    if head[..m] != MAGIC[..m] {
        return Err(Error::bad_input("magic", "this is not a skyloc region bundle"));
    }
    match head.get(8..12) {
        Some(v) => Ok(u32::from_le_bytes([v[0], v[1], v[2], v[3]])),
        None => Err(Error::bad_input("file", format!("{len} bytes is truncated"))),
    }
}

fn unsupported_version(version: u32) -> Error {
    Error::unsupported(
        "format version",
        format!("version {version}; this build reads versions 1 and {FORMAT_VERSION}"),
    )
}

impl Bundle {
    /// Opens bundle bytes held in memory (version 1 or 2).
    ///
    /// Version 1 is checked and decoded whole (digest, header, every
    /// section). Version 2 bytes are copied into an in-memory source
    /// and opened as by [`Bundle::open`]: the index is checked now, each
    /// block when it is read.
    ///
    /// Errors: [`Error::BadInput`] for a file that is not a bundle, truncated,
    /// corrupt or inconsistent (naming what), [`Error::Unsupported`] for
    /// another format version, [`Error::LimitExceeded`] above `limits`.
    ///
    /// ```
    /// use skyloc::geo::georef::{Crs, GeoTransform, TileGeoref};
    /// use skyloc::region::bundle::{
    ///     write_bundle, Bundle, BundleLimits, ModelIdentity, TileInput, TilingInfo,
    /// };
    ///
    /// let model = ModelIdentity {
    ///     sha256: "0".repeat(64),
    ///     name: "demo".into(),
    ///     input_size: (256, 256),
    ///     descriptor_dim: 2,
    ///     global_dim: 2,
    /// };
    /// let transform = GeoTransform::new(Crs::LocalMetric, 0.0, 64.0, 1.0, 1.0)?;
    /// let tile = TileInput {
    ///     region: "demo".into(),
    ///     georef: TileGeoref::new("t.png", 64, 64, transform)?,
    ///     network_gsd_m: 0.25,
    ///     global: vec![1.0, 0.0],
    ///     keypoints: vec![[10.0, 20.0]],
    ///     scores: vec![0.9],
    ///     descriptors: vec![0.6, 0.8],
    ///     image: Vec::new(),
    ///     image_mime: "image/png".into(),
    /// };
    /// let bytes = write_bundle(&model, &TilingInfo::new(64.0, 0.5, 512), &[tile])?;
    /// let bundle = Bundle::from_bytes(&bytes, &BundleLimits::default())?;
    /// assert_eq!(bundle.len(), 1);
    /// assert_eq!(bundle.georef(0).unwrap().name, "t.png");
    /// assert_eq!(bundle.features(0)?.keypoints, vec![[10.0, 20.0]]);
    /// # Ok::<(), skyloc::Error>(())
    /// ```
    pub fn from_bytes(bytes: &[u8], limits: &BundleLimits) -> Result<Bundle> {
        let head = &bytes[..bytes.len().min(12)];
        match sniff_version(head, bytes.len() as u64).context("region bundle")? {
            v1::VERSION => Bundle::from_v1(bytes, limits).context("region bundle"),
            v2::VERSION => Bundle::open(Box::new(bytes.to_vec()), limits),
            v => Err(unsupported_version(v).context("region bundle")),
        }
    }

    /// Opens the bundle in `source`: reads and checks its header and index
    /// (version 2), or reads it whole (version 1).
    ///
    /// Errors: as [`Bundle::from_bytes`], and the source's own read errors.
    pub fn open(source: Box<dyn ByteSource>, limits: &BundleLimits) -> Result<Bundle> {
        let source: Arc<dyn ByteSource> = Arc::from(source);
        Bundle::open_shared(source, limits).context("region bundle")
    }

    /// Opens the bundle file at `path` (positioned reads, [`FileSource`]).
    ///
    /// Errors: as [`Bundle::open`]; the path names the file in every error.
    ///
    /// ```no_run
    /// use skyloc::region::bundle::{Bundle, BundleLimits};
    ///
    /// let bundle = Bundle::open_path("region.skyb".as_ref(), &BundleLimits::default())?;
    /// bundle.check_model(&skyloc::region::bundle::sha256_hex(&std::fs::read("skyloc.onnx")?))?;
    /// println!("{} tiles of {:?}", bundle.len(), bundle.regions());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open_path(path: &std::path::Path, limits: &BundleLimits) -> Result<Bundle> {
        let source = FileSource::open(path)?;
        Bundle::open(Box::new(source), limits).with_context(|| path.display())
    }

    fn open_shared(source: Arc<dyn ByteSource>, limits: &BundleLimits) -> Result<Bundle> {
        let len = source.len();
        let mut head = vec![0u8; len.min(v2::HEADER_BYTES) as usize];
        source.read_at(0, &mut head)?;
        match sniff_version(&head, len)? {
            v1::VERSION => {
                if len > limits.max_bytes {
                    return Err(Error::limit("bytes", limits.max_bytes, len));
                }
                let mut all = vec![0u8; len as usize];
                source.read_at(0, &mut all)?;
                Bundle::from_v1(&all, limits)
            }
            v2::VERSION => v2::open(source, &head, limits),
            v => Err(unsupported_version(v)),
        }
    }

    fn from_v1(bytes: &[u8], limits: &BundleLimits) -> Result<Bundle> {
        let (header, payload) = v1::split(bytes, limits)?;
        let l = v1::load(header, payload, limits)?;
        Ok(Bundle {
            version: v1::VERSION,
            model: l.header.model,
            regions: l.header.regions,
            tiling: l.header.tiling,
            global_coding: GlobalCoding::F32,
            entries: Arc::new(l.entries),
            globals: Arc::new(l.globals),
            store: Store::Loaded { features: l.features, images: Arc::new(l.images) },
        })
    }

    /// The file's format version (1 or 2).
    pub fn version(&self) -> u32 {
        self.version
    }

    /// The model the features were computed with.
    pub fn model(&self) -> &ModelIdentity {
        &self.model
    }

    /// Names of the regions, in tile order of first appearance.
    pub fn regions(&self) -> &[String] {
        &self.regions
    }

    /// How the tiles were cut (informational; the georeferences are
    /// authoritative).
    pub fn tiling(&self) -> &TilingInfo {
        &self.tiling
    }

    /// How the global descriptors are stored (version 1: always `f32`).
    pub fn global_coding(&self) -> GlobalCoding {
        self.global_coding
    }

    /// Number of tiles; tile ids are `0..len()`.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the bundle has no tiles.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Every tile's entry, indexed by tile id.
    pub fn entries(&self) -> &[TileEntry] {
        &self.entries
    }

    /// Tile `id`'s entry; `None` for an unknown id.
    pub fn entry(&self, id: usize) -> Option<&TileEntry> {
        self.entries.get(id)
    }

    /// Tile `id`'s georeference; `None` for an unknown id.
    pub fn georef(&self, id: usize) -> Option<&TileGeoref> {
        self.entries.get(id).map(|e| &e.georef)
    }

    /// The tiles' georeferences, indexed by tile id.
    pub fn georefs(&self) -> Vec<TileGeoref> {
        self.entries.iter().map(|e| e.georef.clone()).collect()
    }

    /// The global descriptor matrix: [`Bundle::len`] rows of `G` values
    /// (`G` = [`ModelIdentity::global_dim`]), row-major by tile id.
    pub fn globals(&self) -> &[f32] {
        &self.globals
    }

    /// Tile `id`'s global descriptor; `None` for an unknown id.
    pub fn global(&self, id: usize) -> Option<&[f32]> {
        let g = self.model.global_dim;
        self.globals.get(id.checked_mul(g)?..(id + 1).checked_mul(g)?)
    }

    fn known(&self, id: usize) -> Result<&TileEntry> {
        self.entries.get(id).ok_or_else(|| {
            Error::bad_input(
                "region bundle",
                format!("there is no tile {id}: the bundle has {} tiles", self.len()),
            )
        })
    }

    /// Tile `id`'s local features: read from its features block and checked
    /// on first use, then from the cache while they stay in it.
    ///
    /// Errors: [`Error::BadInput`] naming the tile for a damaged block (its
    /// checksum, a non-finite value, an all-zero descriptor) or an unknown id;
    /// the source's read errors. Other tiles are not affected.
    pub fn features(&self, id: usize) -> Result<Arc<TileFeatures>> {
        let entry = self.known(id)?;
        match &self.store {
            Store::Loaded { features, .. } => features
                .get(id)
                .cloned()
                .ok_or_else(|| Error::internal("region bundle", "features out of step")),
            Store::Blocks(b) => b.features(id, entry).context("region bundle"),
            Store::Union(u) => u.features(id),
        }
    }

    /// Image bytes of tile `id` (see [`TileEntry::image_mime`]), read and
    /// checked now (images are not cached).
    ///
    /// Errors: as [`Bundle::features`].
    pub fn image(&self, id: usize) -> Result<Vec<u8>> {
        let entry = self.known(id)?;
        match &self.store {
            Store::Loaded { images, .. } => images
                .get(id)
                .cloned()
                .ok_or_else(|| Error::internal("region bundle", "images out of step")),
            Store::Blocks(b) => b.image(id, entry).context("region bundle"),
            Store::Union(u) => u.image(id),
        }
    }

    /// Reads and checks every block (features decoded, not cached): the
    /// whole-file check of version 1, on demand.
    ///
    /// Errors: the first damaged tile's, as [`Bundle::features`].
    pub fn verify(&self) -> Result<()> {
        match &self.store {
            Store::Loaded { .. } => Ok(()),
            Store::Union(u) => u.verify(),
            Store::Blocks(b) => {
                for (id, entry) in self.entries.iter().enumerate() {
                    b.read_features(id, entry).context("region bundle")?;
                    b.image(id, entry).context("region bundle")?;
                }
                Ok(())
            }
        }
    }

    /// What the features cache holds and has done (version 1: nothing, its
    /// features are all in memory).
    pub fn cache_stats(&self) -> CacheStats {
        match &self.store {
            Store::Loaded { .. } => CacheStats::default(),
            Store::Blocks(b) => b.cache_stats(),
            Store::Union(u) => u.cache_stats(),
        }
    }

    /// [`Error::BadInput`] unless the bundle was made with the model whose
    /// ONNX bytes hash to `model_sha256` (lower-case hex).
    pub fn check_model(&self, model_sha256: &str) -> Result<()> {
        if self.model.sha256 != model_sha256 {
            return Err(Error::bad_input(
                "region bundle",
                format!(
                    "it was built with model {} ({}), not with the loaded model ({}); rebuild it with `skyloc bundle`",
                    self.model.name,
                    short(&self.model.sha256),
                    short(model_sha256)
                ),
            ));
        }
        Ok(())
    }
}

fn short(hex: &str) -> &str {
    hex.get(..12).unwrap_or(hex)
}

/// Refuses two tiles with the same georeference and the same features: the
/// same imagery given twice (a folder named twice, or a copy of it). Such a
/// twin would count as a second tile confirming every fix there
/// (`localize::MIN_CONFIRMING_TILES`) and double the pose's correspondences.
///
/// `tiles` yields each tile's georeference, keypoints and descriptors, in
/// tile id order; tiles without keypoints are not compared.
///
/// # Errors
///
/// [`Error::BadInput`] naming the first repeated pair.
pub fn check_no_repeated_tile<'a>(
    tiles: impl Iterator<Item = (&'a TileGeoref, &'a [[f64; 2]], &'a [f32])>,
) -> Result<()> {
    check_repeated(tiles.enumerate().map(|(id, (g, k, d))| (id, g, k, d)))
}

/// The key under which two georeferences are the same place: the CRS (its
/// EPSG code, 0 for local), the size and the exact bits of the transform.
type GeorefKey = (u32, u32, u32, u64, u64, u64, u64);

/// A hash of a global descriptor's exact bits: tiles are grouped by it, and
/// their descriptors compared exactly within a group, without a copy of
/// every descriptor (98 MiB for 10⁵ 256-D tiles) as keys.
fn global_hash(global: &[f32]) -> u64 {
    use std::hash::Hasher;
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for v in global {
        h.write_u32(v.to_bits());
    }
    h.finish()
}

/// Whether two global descriptors hold the same bits.
fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn georef_key(g: &TileGeoref) -> GeorefKey {
    let t = &g.transform;
    (
        t.crs.epsg().unwrap_or(0),
        g.width,
        g.height,
        t.origin_x.to_bits(),
        t.origin_y.to_bits(),
        t.pixel_width.to_bits(),
        t.pixel_height.to_bits(),
    )
}

/// [`check_no_repeated_tile`] over `(tile id, georef, keypoints, descriptors)`.
fn check_repeated<'a>(
    tiles: impl Iterator<Item = (usize, &'a TileGeoref, &'a [[f64; 2]], &'a [f32])>,
) -> Result<()> {
    type Seen<'a> = Vec<(usize, &'a TileGeoref, &'a [[f64; 2]], &'a [f32])>;
    let mut seen: std::collections::HashMap<GeorefKey, Seen<'a>> = std::collections::HashMap::new();
    for (id, g, kp, desc) in tiles {
        if kp.is_empty() {
            continue; // a tile without keypoints confirms nothing
        }
        let same_place = seen.entry(georef_key(g)).or_default();
        let twin = same_place
            .iter()
            .find(|(_, h, k, d)| h.transform.crs == g.transform.crs && *k == kp && *d == desc);
        if let Some((first, h, _, _)) = twin {
            return Err(repeated(*first, &h.name, id, &g.name));
        }
        same_place.push((id, g, kp, desc));
    }
    Ok(())
}

fn repeated(first: usize, first_name: &str, id: usize, name: &str) -> Error {
    Error::bad_input(
        "tiles",
        format!(
            "tile {first} ({first_name}) and tile {id} ({name}) are the same imagery at the same \
             place: was a folder given twice? Build the bundle with each folder once"
        ),
    )
}

/// The writer's checks of one record against the model: counts, finite
/// values, a positive GSD, a valid georeference. `what` names the tile.
fn check_record(t: &TileInput, model: &ModelIdentity, what: &str) -> Result<()> {
    let n = t.keypoints.len();
    if t.global.len() != model.global_dim {
        return Err(Error::bad_input(
            what,
            format!(
                "global descriptor has {} values, the model {}",
                t.global.len(),
                model.global_dim
            ),
        ));
    }
    if t.scores.len() != n || t.descriptors.len() != n * model.descriptor_dim {
        return Err(Error::bad_input(
            what,
            format!(
                "{n} keypoints, {} scores, {} descriptor values",
                t.scores.len(),
                t.descriptors.len()
            ),
        ));
    }
    let finite = t.global.iter().chain(&t.scores).chain(&t.descriptors).all(|v| v.is_finite())
        && t.keypoints.iter().all(|p| p[0].is_finite() && p[1].is_finite());
    if !finite || !t.network_gsd_m.is_finite() || t.network_gsd_m <= 0.0 {
        return Err(Error::bad_input(what, "a value is not finite"));
    }
    t.georef.validate().context(what)
}

/// Both descriptor dimensions positive and within `limits`.
fn check_dims(model: &ModelIdentity, limits: &BundleLimits) -> Result<()> {
    for (what, dim) in
        [("descriptor dimension", model.descriptor_dim), ("global dimension", model.global_dim)]
    {
        if dim == 0 {
            return Err(Error::bad_input(what, "is 0"));
        }
        if dim as u64 > limits.max_descriptor_dim {
            return Err(Error::limit(what, limits.max_descriptor_dim, dim as u64));
        }
    }
    Ok(())
}

fn check_gsd(gsd: f64) -> Result<()> {
    if !(gsd.is_finite() && gsd > 0.0) {
        return Err(Error::bad_input("network_gsd_m", format!("{gsd} is not a positive number")));
    }
    Ok(())
}

fn quantize(v: f32) -> i8 {
    (v * DESCRIPTOR_QUANT_SCALE).round().clamp(-127.0, 127.0) as i8
}

/// Decodes stored features: keypoints `f32 × 2n` (`xy`), scores `f32 × n`,
/// quantized descriptors `i8 × n·D` (`q`), dequantized and renormalized.
///
/// Errors ([`Error::BadInput`]): a non-finite keypoint or score, an all-zero
/// descriptor.
fn decode_features(xy: &[u8], scores: &[u8], q: &[u8], d: usize) -> Result<TileFeatures> {
    let xy = f32s(xy);
    let scores = f32s(scores);
    if !xy.iter().chain(&scores).all(|v| v.is_finite()) {
        return Err(Error::bad_input("features", "a value is not finite"));
    }
    let keypoints: Vec<[f64; 2]> =
        xy.chunks_exact(2).map(|p| [f64::from(p[0]), f64::from(p[1])]).collect();
    let mut descriptors = Vec::with_capacity(q.len());
    for row in q.chunks_exact(d) {
        let v: Vec<f32> =
            row.iter().map(|&b| f32::from(b as i8) / DESCRIPTOR_QUANT_SCALE).collect();
        let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        if norm <= 0.0 {
            return Err(Error::bad_input("descriptors", "a descriptor is all zeros"));
        }
        descriptors.extend(v.iter().map(|x| x / norm));
    }
    Ok(TileFeatures { keypoints, scores, descriptors })
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geo::georef::{Crs, GeoTransform};
    use crate::rng::SplitMix64;

    pub(crate) fn model() -> ModelIdentity {
        ModelIdentity {
            sha256: sha256_hex(b"model"),
            name: "m".into(),
            input_size: (224, 224),
            descriptor_dim: 8,
            global_dim: 4,
        }
    }

    pub(crate) fn unit_rows(seed: u64, n: usize, d: usize) -> Vec<f32> {
        let mut r = SplitMix64::new(seed);
        let mut v: Vec<f32> = (0..n * d).map(|_| (r.next_f64() * 2.0 - 1.0) as f32).collect();
        for row in v.chunks_exact_mut(d) {
            let s = row.iter().map(|x| x * x).sum::<f32>().sqrt();
            row.iter_mut().for_each(|x| *x /= s);
        }
        v
    }

    /// A tile at the same place for every name (features differ by `n`).
    pub(crate) fn record(name: &str, n: usize) -> TileInput {
        TileInput {
            region: "r".into(),
            georef: TileGeoref {
                name: name.into(),
                width: 200,
                height: 100,
                transform: GeoTransform {
                    crs: Crs::LocalMetric,
                    origin_x: 10.0,
                    origin_y: 20.0,
                    pixel_width: 0.5,
                    pixel_height: 0.5,
                },
            },
            network_gsd_m: 0.45,
            global: unit_rows(1, 1, 4),
            keypoints: (0..n).map(|k| [k as f64 + 0.25, 2.0 * k as f64]).collect(),
            scores: (0..n).map(|k| k as f32).collect(),
            descriptors: unit_rows(2 + n as u64, n, 8),
            image: vec![1, 2, 3],
            image_mime: "image/png".into(),
        }
    }

    /// `count` tiles side by side in two regions, each with its own
    /// features, global descriptor and image.
    pub(crate) fn grid(count: usize) -> Vec<TileInput> {
        (0..count)
            .map(|i| {
                let mut r = record(&format!("t@{i}"), 3 + i % 5);
                r.region = if i % 3 == 2 { "s".into() } else { "r".into() };
                r.georef.transform.origin_x = 10.0 + 100.0 * i as f64;
                r.global = unit_rows(100 + i as u64, 1, 4);
                r.descriptors = unit_rows(200 + i as u64, r.keypoints.len(), 8);
                r.image = (0..10 + i).map(|b| (b * 7 + i) as u8).collect();
                if i % 2 == 1 {
                    r.image_mime = "image/jpeg".into();
                }
                r
            })
            .collect()
    }

    pub(crate) fn tiling() -> TilingInfo {
        TilingInfo::new(100.0, 0.5, 512)
    }

    /// Everything two opened bundles hold, compared value by value.
    pub(crate) fn assert_same_values(a: &Bundle, b: &Bundle) {
        assert_eq!(a.len(), b.len());
        assert_eq!(a.model(), b.model());
        assert_eq!(a.regions(), b.regions());
        assert_eq!(a.tiling(), b.tiling());
        assert_eq!(a.entries(), b.entries());
        assert_eq!(a.globals(), b.globals());
        for id in 0..a.len() {
            assert_eq!(a.features(id).unwrap(), b.features(id).unwrap(), "tile {id}");
            assert_eq!(a.image(id).unwrap(), b.image(id).unwrap(), "tile {id}");
        }
    }

    #[test]
    fn other_files_and_versions_are_named() {
        let e = Bundle::from_bytes(b"\x89PNG\r\n\x1a\n....", &BundleLimits::default()).unwrap_err();
        assert!(e.to_string().contains("not a skyloc region bundle"), "{e}");
        for mut bytes in [
            write_bundle(&model(), &tiling(), &[record("a", 1)]).unwrap(),
            v1::write(&model(), &tiling(), &[record("a", 1)]).unwrap(),
        ] {
            bytes[8] = 9;
            assert_eq!(
                Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap_err().kind(),
                crate::ErrorKind::Unsupported
            );
        }
        let e = Bundle::from_bytes(b"SKYL", &BundleLimits::default()).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
    }

    #[test]
    fn inconsistent_records_are_refused_by_the_writer() {
        let mut r = record("a", 3);
        r.scores.pop();
        assert!(write_bundle(&model(), &tiling(), &[r]).is_err());
        let mut r = record("a", 3);
        r.global.push(0.0);
        assert!(write_bundle(&model(), &tiling(), &[r]).is_err());
        let mut r = record("a", 3);
        r.keypoints[1][0] = f64::NAN;
        assert!(write_bundle(&model(), &tiling(), &[r]).is_err());
        let mut r = record("a", 3);
        r.image_mime = "image/webp".into();
        let e = write_bundle(&model(), &tiling(), &[r]).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Unsupported, "{e}");
    }

    #[test]
    fn an_opened_bundle_is_shared_between_threads() {
        fn send_sync<T: Send + Sync>() {}
        send_sync::<Bundle>();
        let bytes = write_bundle(&model(), &tiling(), &grid(6)).unwrap();
        let b = Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap();
        let want: Vec<_> = (0..b.len()).map(|id| b.features(id).unwrap()).collect();
        let copy = b.clone();
        std::thread::scope(|s| {
            for _ in 0..3 {
                s.spawn(|| {
                    for id in (0..copy.len()).rev() {
                        assert_eq!(copy.features(id).unwrap(), want[id]);
                    }
                });
            }
        });
        assert_eq!(b.cache_stats().entries, b.len(), "clones share one cache");
    }

    #[test]
    fn tile_ids_out_of_range_are_errors_not_panics() {
        let bytes = write_bundle(&model(), &tiling(), &grid(2)).unwrap();
        let b = Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap();
        assert!(b.features(2).is_err() && b.image(usize::MAX).is_err());
        assert!(b.global(2).is_none() && b.global(usize::MAX).is_none() && b.entry(2).is_none());
    }
}

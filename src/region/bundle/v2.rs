//! Format version 2: blocks then an index, read lazily, checked per block.
//! The layout and the reasons for it are in the [parent module's
//! docs](super); this module holds its codec: the [`OnDiskHeader`], the index's
//! [`IndexJson`] and tile [`OnDiskRecord`]s, the streaming [`BundleWriter`] and the
//! reader behind [`Bundle::open`].

use super::cache::{CacheStats, Lru};
use super::{
    check_dims, check_gsd, check_record, check_repeated, decode_features, f32s, georef_key,
    global_hash, quantize, repeated, same_bits, Bundle, BundleLimits, ByteSource, GeorefKey,
    GlobalCoding, ModelIdentity, Store, TileEntry, TileFeatures, TileInput, TilingInfo,
    FORMAT_NAME, MAGIC,
};
use crate::error::{excerpt, json_reason, Error, Result, ResultExt};
use crate::geo::georef::{Crs, GeoTransform, TileGeoref};
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::io::{Seek, SeekFrom, Write};
use std::sync::Arc;

/// This format's version number.
pub const VERSION: u32 = 2;

/// Bytes of the fixed header at offset 0.
pub const HEADER_BYTES: u64 = 64;

/// Bytes of one tile record in the index's tile table.
pub const RECORD_BYTES: usize = 128;

/// Image MIME types and their codes in an [`OnDiskRecord`].
const MIMES: [(u32, &str); 2] = [(1, "image/jpeg"), (2, "image/png")];

/// The record code of an image MIME type.
pub fn mime_code(mime: &str) -> Option<u32> {
    MIMES.iter().find(|(_, m)| *m == mime).map(|(c, _)| *c)
}

/// The image MIME type of a record code.
pub fn mime_name(code: u32) -> Option<&'static str> {
    MIMES.iter().find(|(c, _)| *c == code).map(|(_, m)| *m)
}

fn le<const N: usize>(b: &[u8], at: usize) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(&b[at..at + N]);
    a
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(le(b, at))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(le(b, at))
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(le(b, at))
}

fn put(b: &mut [u8], at: usize, v: &[u8]) {
    b[at..at + v.len()].copy_from_slice(v);
}

/// The fixed 64-byte on-disk header.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OnDiskHeader {
    /// Feature flags; 0 (none is defined).
    pub flags: u32,
    /// Where the index starts.
    pub index_offset: u64,
    /// Index length, bytes.
    pub index_len: u64,
    /// CRC-32 of the index bytes.
    pub index_crc32: u32,
    /// Where the blocks start (64).
    pub blocks_offset: u64,
    /// Length of the blocks area, bytes.
    pub blocks_len: u64,
}

impl OnDiskHeader {
    /// The header's 64 bytes, its CRC-32 in the last four.
    pub fn encode(&self) -> [u8; HEADER_BYTES as usize] {
        let mut b = [0u8; HEADER_BYTES as usize];
        put(&mut b, 0, &MAGIC);
        put(&mut b, 8, &VERSION.to_le_bytes());
        put(&mut b, 12, &self.flags.to_le_bytes());
        put(&mut b, 16, &self.index_offset.to_le_bytes());
        put(&mut b, 24, &self.index_len.to_le_bytes());
        put(&mut b, 32, &self.index_crc32.to_le_bytes());
        put(&mut b, 36, &self.blocks_offset.to_le_bytes());
        put(&mut b, 44, &self.blocks_len.to_le_bytes());
        let crc = crc32fast::hash(&b[..60]);
        put(&mut b, 60, &crc.to_le_bytes());
        b
    }

    /// Parses and checks header bytes: magic, version, checksum, flags.
    ///
    /// Errors: [`Error::BadInput`] for another file or a damaged header,
    /// [`Error::Unsupported`] for another version or unknown flags.
    pub fn decode(b: &[u8; HEADER_BYTES as usize]) -> Result<OnDiskHeader> {
        if b[..8] != MAGIC {
            return Err(Error::bad_input("magic", "this is not a skyloc region bundle"));
        }
        let version = u32_at(b, 8);
        if version != VERSION {
            return Err(Error::unsupported("format version", format!("version {version}")));
        }
        if crc32fast::hash(&b[..60]) != u32_at(b, 60) {
            return Err(Error::bad_input("header", "checksum mismatch: the file is damaged"));
        }
        let flags = u32_at(b, 12);
        if flags != 0 {
            return Err(Error::unsupported(
                "header flags",
                format!("{flags:#x}: this build knows no flags"),
            ));
        }
        Ok(OnDiskHeader {
            flags,
            index_offset: u64_at(b, 16),
            index_len: u64_at(b, 24),
            index_crc32: u32_at(b, 32),
            blocks_offset: u64_at(b, 36),
            blocks_len: u64_at(b, 44),
        })
    }
}

/// How the stored values are coded; every name is checked at open.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Codings {
    /// Keypoint positions: `"f32"`.
    pub keypoints: String,
    /// Keypoint scores: `"f32"`.
    pub scores: String,
    /// Local descriptors: `"i8"` (`round(127·d)`).
    pub descriptors: String,
    /// Global descriptors: `"f32"` or `"f16"` ([`GlobalCoding`]).
    pub global: String,
}

/// The index's JSON.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IndexJson {
    /// Always `"skyloc-bundle"`.
    pub format: String,
    /// The model the features were computed with.
    pub model: ModelIdentity,
    /// Names of the regions, in tile order of first appearance.
    pub regions: Vec<String>,
    /// How the tiles were cut.
    pub tiling: TilingInfo,
    /// Number of tiles (records in the tile table).
    pub tiles: u64,
    /// Bytes of one record ([`RECORD_BYTES`]).
    pub record_bytes: u64,
    /// Bytes of the names table.
    pub names_bytes: u64,
    /// How the stored values are coded.
    pub codings: Codings,
}

/// Where one block lies and its checksum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Span {
    /// Offset from the bundle's first byte.
    pub offset: u64,
    /// Length, bytes.
    pub len: u64,
    /// CRC-32 of the block's bytes.
    pub crc32: u32,
}

impl Span {
    fn end(&self) -> Option<u64> {
        self.offset.checked_add(self.len)
    }
}

/// One tile's fixed-size on-disk record in the tile table.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OnDiskRecord {
    /// EPSG code of the CRS, 0 for a local metric frame.
    pub epsg: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Index into [`IndexJson::regions`].
    pub region: u32,
    /// See [`GeoTransform::origin_x`].
    pub origin_x: f64,
    /// See [`GeoTransform::origin_y`].
    pub origin_y: f64,
    /// See [`GeoTransform::pixel_width`].
    pub pixel_width: f64,
    /// See [`GeoTransform::pixel_height`].
    pub pixel_height: f64,
    /// See [`TileEntry::network_gsd_m`].
    pub network_gsd_m: f64,
    /// Number of keypoints `n`.
    pub keypoints: u32,
    /// Image MIME code ([`mime_name`]).
    pub image_mime: u32,
    /// Offset of the name in the names table.
    pub name_offset: u64,
    /// Length of the name, bytes.
    pub name_len: u32,
    /// The features block.
    pub features: Span,
    /// The image block.
    pub image: Span,
}

impl OnDiskRecord {
    /// The record's bytes (reserved bytes 0).
    pub fn encode(&self) -> [u8; RECORD_BYTES] {
        let mut b = [0u8; RECORD_BYTES];
        put(&mut b, 0, &self.epsg.to_le_bytes());
        put(&mut b, 4, &self.width.to_le_bytes());
        put(&mut b, 8, &self.height.to_le_bytes());
        put(&mut b, 12, &self.region.to_le_bytes());
        put(&mut b, 16, &self.origin_x.to_le_bytes());
        put(&mut b, 24, &self.origin_y.to_le_bytes());
        put(&mut b, 32, &self.pixel_width.to_le_bytes());
        put(&mut b, 40, &self.pixel_height.to_le_bytes());
        put(&mut b, 48, &self.network_gsd_m.to_le_bytes());
        put(&mut b, 56, &self.keypoints.to_le_bytes());
        put(&mut b, 60, &self.image_mime.to_le_bytes());
        put(&mut b, 64, &self.name_offset.to_le_bytes());
        put(&mut b, 72, &self.name_len.to_le_bytes());
        put(&mut b, 76, &self.features.crc32.to_le_bytes());
        put(&mut b, 80, &self.features.offset.to_le_bytes());
        put(&mut b, 88, &self.features.len.to_le_bytes());
        put(&mut b, 96, &self.image.offset.to_le_bytes());
        put(&mut b, 104, &self.image.len.to_le_bytes());
        put(&mut b, 112, &self.image.crc32.to_le_bytes());
        b
    }

    /// Parses a record's bytes (the fields are checked by the reader, which
    /// knows the file).
    pub fn decode(b: &[u8; RECORD_BYTES]) -> OnDiskRecord {
        OnDiskRecord {
            epsg: u32_at(b, 0),
            width: u32_at(b, 4),
            height: u32_at(b, 8),
            region: u32_at(b, 12),
            origin_x: f64_at(b, 16),
            origin_y: f64_at(b, 24),
            pixel_width: f64_at(b, 32),
            pixel_height: f64_at(b, 40),
            network_gsd_m: f64_at(b, 48),
            keypoints: u32_at(b, 56),
            image_mime: u32_at(b, 60),
            name_offset: u64_at(b, 64),
            name_len: u32_at(b, 72),
            features: Span { crc32: u32_at(b, 76), offset: u64_at(b, 80), len: u64_at(b, 88) },
            image: Span { offset: u64_at(b, 96), len: u64_at(b, 104), crc32: u32_at(b, 112) },
        }
    }
}

/// Bytes of a features block of `n` keypoints of dimension `d`.
fn features_len(n: u64, d: usize) -> u128 {
    u128::from(n) * (12 + d as u128)
}

/// A tile whose features are already coded as a features block.
pub(crate) struct Encoded<'a> {
    pub region: &'a str,
    pub georef: &'a TileGeoref,
    pub network_gsd_m: f64,
    pub global: Vec<f32>,
    pub keypoints: usize,
    pub block: Vec<u8>,
    pub image: &'a [u8],
    pub image_mime: &'a str,
}

impl Encoded<'_> {
    /// The features block's keypoints, scores and descriptors (its length
    /// already checked against the keypoint count).
    fn sections(&self) -> (&[u8], &[u8], &[u8]) {
        let n = self.keypoints;
        let (xy, rest) = self.block.split_at(8 * n);
        let (scores, q) = rest.split_at(4 * n);
        (xy, scores, q)
    }
}

fn output_error(e: &std::io::Error) -> Error {
    Error::io("region bundle output", e)
}

/// Writes a version-2 bundle in one streaming pass: a placeholder header,
/// each tile's blocks as it is added, then the index, and the header filled
/// in by seeking back. Memory holds the index only.
///
/// ```
/// # use skyloc::region::bundle::{BundleWriter, ModelIdentity, TilingInfo};
/// # fn demo(model: &ModelIdentity, tiles: &[skyloc::region::bundle::TileInput]) -> skyloc::Result<()> {
/// let mut w = BundleWriter::new(std::io::Cursor::new(Vec::new()), model, &TilingInfo::new(100.0, 0.5, 512))?;
/// for t in tiles {
///     w.add_tile(t)?;
/// }
/// let bytes = w.finish()?.into_inner();
/// # Ok(()) }
/// ```
pub struct BundleWriter<W: Write + Seek> {
    sink: W,
    /// The sink's position at the bundle's first byte.
    start: u64,
    /// Bytes written from `start`.
    at: u64,
    model: ModelIdentity,
    tiling: TilingInfo,
    coding: GlobalCoding,
    regions: Vec<String>,
    records: Vec<OnDiskRecord>,
    names: Vec<u8>,
    globals: Vec<f32>,
    /// Per place, the tiles there and the SHA-256 of their keypoints and
    /// descriptors (the same imagery twice is refused).
    seen: HashMap<GeorefKey, Vec<(usize, [u8; 32])>>,
}

impl<W: Write + Seek> BundleWriter<W> {
    /// Starts a bundle at `sink`'s current position, for features of `model`.
    ///
    /// Errors: [`Error::BadInput`] for a model with a zero dimension (or one
    /// above the default [`BundleLimits`], which readers would refuse),
    /// [`Error::Io`] from the sink.
    pub fn new(mut sink: W, model: &ModelIdentity, tiling: &TilingInfo) -> Result<Self> {
        check_dims(model, &BundleLimits::default()).context("bundle model")?;
        let start = sink.stream_position().map_err(|e| output_error(&e))?;
        sink.write_all(&[0u8; HEADER_BYTES as usize]).map_err(|e| output_error(&e))?;
        Ok(BundleWriter {
            sink,
            start,
            at: HEADER_BYTES,
            model: model.clone(),
            tiling: tiling.clone(),
            coding: GlobalCoding::default(),
            regions: Vec::new(),
            records: Vec::new(),
            names: Vec::new(),
            globals: Vec::new(),
            seen: HashMap::new(),
        })
    }

    /// Stores the global descriptors in `coding` (default [`GlobalCoding::F16`]).
    pub fn global_coding(mut self, coding: GlobalCoding) -> Self {
        self.coding = coding;
        self
    }

    /// Tiles added so far.
    pub fn tiles(&self) -> usize {
        self.records.len()
    }

    /// Writes tile `t`'s blocks; returns its tile id.
    ///
    /// Errors: as [`super::write_bundle`]; the bundle is unusable after one.
    pub fn add_tile(&mut self, t: &TileInput) -> Result<usize> {
        let what = format!("bundle tile {} ({})", self.records.len(), t.georef.name);
        check_record(t, &self.model, &what)?;
        let n = t.keypoints.len();
        let mut block = Vec::with_capacity(n * (12 + self.model.descriptor_dim));
        for p in &t.keypoints {
            block.extend_from_slice(&(p[0] as f32).to_le_bytes());
            block.extend_from_slice(&(p[1] as f32).to_le_bytes());
        }
        t.scores.iter().for_each(|v| block.extend_from_slice(&v.to_le_bytes()));
        block.extend(t.descriptors.iter().map(|&v| quantize(v) as u8));
        self.add_encoded(Encoded {
            region: &t.region,
            georef: &t.georef,
            network_gsd_m: t.network_gsd_m,
            global: t.global.clone(),
            keypoints: n,
            block,
            image: &t.image,
            image_mime: &t.image_mime,
        })
    }

    /// Writes a tile whose features block is already coded, checking it as
    /// the reader will.
    pub(crate) fn add_encoded(&mut self, t: Encoded<'_>) -> Result<usize> {
        let id = self.records.len();
        let what = format!("bundle tile {id} ({})", t.georef.name);
        let (keypoints, image_mime) = self.check_encoded(&t, &what)?;
        self.check_not_repeated(&t, id)?;
        let region = self.region_index(t.region);
        let name = t.georef.name.as_bytes();
        let name_len = u32::try_from(name.len())
            .map_err(|_| Error::bad_input(&what, "the tile's name is longer than 4 GiB"))?;
        let features =
            Span { offset: self.at, len: t.block.len() as u64, crc32: crc32fast::hash(&t.block) };
        self.write(&t.block)?;
        let image =
            Span { offset: self.at, len: t.image.len() as u64, crc32: crc32fast::hash(t.image) };
        self.write(t.image)?;
        let tr = &t.georef.transform;
        self.records.push(OnDiskRecord {
            epsg: tr.crs.epsg().unwrap_or(0),
            width: t.georef.width,
            height: t.georef.height,
            region: region as u32,
            origin_x: tr.origin_x,
            origin_y: tr.origin_y,
            pixel_width: tr.pixel_width,
            pixel_height: tr.pixel_height,
            network_gsd_m: t.network_gsd_m,
            keypoints,
            image_mime,
            name_offset: self.names.len() as u64,
            name_len,
            features,
            image,
        });
        self.names.extend_from_slice(name);
        self.globals.extend_from_slice(&t.global);
        Ok(id)
    }

    /// Refuses what the reader would refuse; returns the keypoint count and
    /// the image MIME code of the tile's record.
    fn check_encoded(&self, t: &Encoded<'_>, what: &str) -> Result<(u32, u32)> {
        let (d, g) = (self.model.descriptor_dim, self.model.global_dim);
        if t.global.len() != g {
            return Err(Error::bad_input(
                what,
                format!("global descriptor has {} values, the model {g}", t.global.len()),
            ));
        }
        if !t.global.iter().all(|v| v.is_finite()) {
            return Err(Error::bad_input(what, "a value is not finite"));
        }
        if self.coding == GlobalCoding::F16 {
            if let Some(v) = t.global.iter().find(|v| v.abs() > f32::from(half::f16::MAX)) {
                return Err(Error::bad_input(
                    what,
                    format!("global descriptor value {v} does not fit f16"),
                ));
            }
        }
        check_gsd(t.network_gsd_m).context(what)?;
        t.georef.validate().context(what)?;
        let n = t.keypoints;
        let n32 =
            u32::try_from(n).map_err(|_| Error::limit(what, u64::from(u32::MAX), n as u64))?;
        if t.block.len() as u128 != features_len(n as u64, d) {
            return Err(Error::internal(
                what,
                format!("a features block of {} bytes for {n} keypoints", t.block.len()),
            ));
        }
        let (xy, scores, q) = t.sections();
        // What the reader will refuse is refused now: keypoints that are not
        // finite as f32, all-zero descriptors.
        decode_features(xy, scores, q, d).context(what)?;
        let mime = mime_code(t.image_mime).ok_or_else(|| {
            Error::unsupported(
                what,
                format!("image type {:?}: a bundle stores image/jpeg or image/png", t.image_mime),
            )
        })?;
        Ok((n32, mime))
    }

    /// Refuses a tile whose place, keypoints and descriptors equal an earlier
    /// tile's (the same imagery twice), and remembers this one's.
    fn check_not_repeated(&mut self, t: &Encoded<'_>, id: usize) -> Result<()> {
        if t.keypoints == 0 {
            return Ok(());
        }
        let (xy, _, q) = t.sections();
        let mut h = Sha256::new();
        h.update(xy);
        h.update(q);
        let digest: [u8; 32] = h.finalize().into();
        let same_place = self.seen.entry(georef_key(t.georef)).or_default();
        if let Some(&(first, _)) = same_place.iter().find(|(_, s)| *s == digest) {
            let r = self.records[first];
            let name = self
                .names
                .get(r.name_offset as usize..(r.name_offset + u64::from(r.name_len)) as usize)
                .map(String::from_utf8_lossy)
                .unwrap_or_default();
            return Err(repeated(first, &name, id, &t.georef.name));
        }
        same_place.push((id, digest));
        Ok(())
    }

    /// The index of `region` in the regions list, added when new.
    fn region_index(&mut self, region: &str) -> usize {
        match self.regions.iter().position(|r| r == region) {
            Some(i) => i,
            None => {
                self.regions.push(region.to_owned());
                self.regions.len() - 1
            }
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.sink.write_all(bytes).map_err(|e| output_error(&e))?;
        self.at += bytes.len() as u64;
        Ok(())
    }

    /// Writes the index, fills in the header and returns the sink, positioned
    /// after the bundle's last byte.
    ///
    /// Errors: [`Error::Io`] from the sink.
    pub fn finish(mut self) -> Result<W> {
        let json = IndexJson {
            format: FORMAT_NAME.into(),
            model: self.model.clone(),
            regions: std::mem::take(&mut self.regions),
            tiling: self.tiling.clone(),
            tiles: self.records.len() as u64,
            record_bytes: RECORD_BYTES as u64,
            names_bytes: self.names.len() as u64,
            codings: Codings {
                keypoints: "f32".into(),
                scores: "f32".into(),
                descriptors: "i8".into(),
                global: self.coding.name().into(),
            },
        };
        let json = serde_json::to_vec(&json)
            .map_err(|e| Error::internal("bundle index", e.to_string()))?;
        let json_len = u32::try_from(json.len())
            .map_err(|_| Error::limit("bundle index JSON bytes", u64::from(u32::MAX), 0))?;
        let mut index = Vec::with_capacity(
            4 + json.len()
                + self.records.len() * RECORD_BYTES
                + self.names.len()
                + self.globals.len() * self.coding.value_bytes(),
        );
        index.extend_from_slice(&json_len.to_le_bytes());
        index.extend_from_slice(&json);
        self.records.iter().for_each(|r| index.extend_from_slice(&r.encode()));
        index.extend_from_slice(&self.names);
        match self.coding {
            GlobalCoding::F32 => {
                self.globals.iter().for_each(|v| index.extend_from_slice(&v.to_le_bytes()))
            }
            GlobalCoding::F16 => self
                .globals
                .iter()
                .for_each(|v| index.extend_from_slice(&half::f16::from_f32(*v).to_le_bytes())),
        }
        let index_offset = self.at;
        let header = OnDiskHeader {
            flags: 0,
            index_offset,
            index_len: index.len() as u64,
            index_crc32: crc32fast::hash(&index),
            blocks_offset: HEADER_BYTES,
            blocks_len: index_offset - HEADER_BYTES,
        };
        self.write(&index)?;
        let end = self.start + self.at;
        (|| {
            self.sink.seek(SeekFrom::Start(self.start))?;
            self.sink.write_all(&header.encode())?;
            self.sink.seek(SeekFrom::Start(end))?;
            self.sink.flush()
        })()
        .map_err(|e| output_error(&e))?;
        Ok(self.sink)
    }
}

/// A version-2 bundle's blocks: where each tile's lie, read on demand.
pub(crate) struct Blocks {
    source: Arc<dyn ByteSource>,
    /// Per tile: features block, image block.
    spans: Vec<(Span, Span)>,
    descriptor_dim: usize,
    cache: Lru<Arc<TileFeatures>>,
}

fn label(id: usize, entry: &TileEntry) -> String {
    format!("tile {id} ({})", entry.georef.name)
}

impl Blocks {
    fn read_block(&self, id: usize, entry: &TileEntry, span: Span, what: &str) -> Result<Vec<u8>> {
        let len = usize::try_from(span.len)
            .map_err(|_| Error::limit(label(id, entry), usize::MAX as u64, span.len))?;
        let mut buf = vec![0u8; len];
        self.source.read_at(span.offset, &mut buf).with_context(|| label(id, entry))?;
        if crc32fast::hash(&buf) != span.crc32 {
            return Err(Error::bad_input(
                label(id, entry),
                format!("{what} block checksum mismatch"),
            ));
        }
        Ok(buf)
    }

    fn spans(&self, id: usize) -> Result<(Span, Span)> {
        self.spans.get(id).copied().ok_or_else(|| Error::internal("bundle blocks", "no such tile"))
    }

    /// Tile `id`'s features, read, checked and decoded now (not cached).
    pub(crate) fn read_features(&self, id: usize, entry: &TileEntry) -> Result<TileFeatures> {
        let block = self.read_block(id, entry, self.spans(id)?.0, "features")?;
        let n = entry.keypoints;
        let d = self.descriptor_dim;
        let parts = block.get(..8 * n).zip(block.get(8 * n..12 * n)).zip(block.get(12 * n..));
        let ((xy, scores), q) = parts
            .filter(|(_, q)| q.len() == n * d)
            .ok_or_else(|| Error::internal(label(id, entry), "features block length"))?;
        decode_features(xy, scores, q, d).with_context(|| label(id, entry))
    }

    /// Tile `id`'s features through the cache.
    pub(crate) fn features(&self, id: usize, entry: &TileEntry) -> Result<Arc<TileFeatures>> {
        self.cache.get_or_load(
            id,
            |f| f.heap_bytes(),
            || self.read_features(id, entry).map(Arc::new),
        )
    }

    /// Tile `id`'s features block as stored (checked, not decoded).
    pub(crate) fn raw_features(&self, id: usize, entry: &TileEntry) -> Result<Vec<u8>> {
        self.read_block(id, entry, self.spans(id)?.0, "features")
    }

    /// Tile `id`'s image bytes, read and checked now.
    pub(crate) fn image(&self, id: usize, entry: &TileEntry) -> Result<Vec<u8>> {
        self.read_block(id, entry, self.spans(id)?.1, "image")
    }

    pub(crate) fn cache_stats(&self) -> CacheStats {
        self.cache.stats()
    }
}

/// Opens a version-2 bundle: `head` is its first bytes (up to 64, fewer only
/// when the file is shorter). Reads the header and the index, nothing else
/// unless tiles share a georeference (their features are compared).
pub(crate) fn open(
    source: Arc<dyn ByteSource>,
    head: &[u8],
    limits: &BundleLimits,
) -> Result<Bundle> {
    let len = source.len();
    let head: &[u8; HEADER_BYTES as usize] = head.try_into().map_err(|_| {
        Error::bad_input(
            "file",
            format!("{len} bytes is truncated: a bundle's header alone is {HEADER_BYTES} bytes"),
        )
    })?;
    let h = OnDiskHeader::decode(head)?;
    let blocks_end = h.blocks_offset.checked_add(h.blocks_len);
    if h.blocks_offset < HEADER_BYTES || blocks_end != Some(h.index_offset) {
        return Err(Error::bad_input(
            "header",
            format!(
                "blocks at {} (+{} bytes) do not lie between the header and the index at {}",
                h.blocks_offset, h.blocks_len, h.index_offset
            ),
        ));
    }
    let index_end = u128::from(h.index_offset) + u128::from(h.index_len);
    if index_end > u128::from(len) {
        return Err(Error::bad_input(
            "file",
            format!("{len} bytes, but its index ends at byte {index_end}: the file is truncated"),
        ));
    }
    if index_end < u128::from(len) {
        return Err(Error::bad_input(
            "file",
            format!(
                "{} bytes follow the index: this is not one bundle",
                u128::from(len) - index_end
            ),
        ));
    }
    if h.index_len > limits.max_index_bytes {
        return Err(Error::limit("index bytes", limits.max_index_bytes, h.index_len));
    }
    let index_len = usize::try_from(h.index_len)
        .map_err(|_| Error::limit("index bytes", usize::MAX as u64, h.index_len))?;
    let mut index = vec![0u8; index_len];
    source.read_at(h.index_offset, &mut index)?;
    if crc32fast::hash(&index) != h.index_crc32 {
        return Err(Error::bad_input("index", "checksum mismatch: the file is damaged"));
    }
    let (json, coding, entries, spans, globals) = parse_index(&index, &h, limits)?;
    let blocks = Arc::new(Blocks {
        source,
        spans,
        descriptor_dim: json.model.descriptor_dim,
        cache: Lru::new(limits.cache_bytes),
    });
    check_repeated_at_open(&blocks, &entries, &globals, json.model.global_dim)?;
    Ok(Bundle {
        version: VERSION,
        model: json.model,
        regions: json.regions,
        tiling: json.tiling,
        global_coding: coding,
        entries: Arc::new(entries),
        globals: Arc::new(globals),
        store: Store::Blocks(blocks),
    })
}

type ParsedIndex = (IndexJson, GlobalCoding, Vec<TileEntry>, Vec<(Span, Span)>, Vec<f32>);

/// The tile table read: per tile, its entry and its features and image blocks.
type TileTable = (Vec<TileEntry>, Vec<(Span, Span)>);

/// The index's sections, each checked: its JSON, the global coding the JSON
/// names, the tile table as entries and block spans, and the global matrix.
fn parse_index(index: &[u8], h: &OnDiskHeader, limits: &BundleLimits) -> Result<ParsedIndex> {
    let (json, json_end) = read_index_json(index, limits)?;
    let coding = check_codings(&json.codings)?;
    check_dims(&json.model, limits)?;
    if json.tiles > limits.max_tiles {
        return Err(Error::limit("tiles", limits.max_tiles, json.tiles));
    }
    if json.record_bytes != RECORD_BYTES as u64 {
        return Err(Error::unsupported(
            "tile table",
            format!(
                "{}-byte records; this build reads {RECORD_BYTES}-byte records",
                json.record_bytes
            ),
        ));
    }
    let (table, names, global_bytes) = index_sections(index, &json, json_end, coding)?;
    let (entries, spans) = read_tile_table(table, names, &json, h, limits)?;
    check_no_overlap(&spans)?;
    let globals = decode_globals(global_bytes, coding, json.model.global_dim, &entries)?;
    Ok((json, coding, entries, spans, globals))
}

/// The index's JSON and the offset where it ends.
fn read_index_json(index: &[u8], limits: &BundleLimits) -> Result<(IndexJson, usize)> {
    let json_len = index
        .get(..4)
        .map(|b| u64::from(u32_at(b, 0)))
        .ok_or_else(|| Error::bad_input("index", "shorter than its JSON length"))?;
    if json_len > limits.max_header_bytes {
        return Err(Error::limit("index JSON bytes", limits.max_header_bytes, json_len));
    }
    let json_end = 4 + json_len as usize;
    let json = index
        .get(4..json_end)
        .ok_or_else(|| Error::bad_input("index", "its JSON runs past the index"))?;
    let json: IndexJson = serde_json::from_slice(json)
        .map_err(|e| Error::bad_input("index JSON", json_reason(&e)))?;
    if json.format != FORMAT_NAME {
        return Err(Error::bad_input(
            "index JSON",
            format!("format {} is not \"{FORMAT_NAME}\"", excerpt(&json.format)),
        ));
    }
    Ok((json, json_end))
}

/// The global coding of an index whose other codings this build reads.
fn check_codings(c: &Codings) -> Result<GlobalCoding> {
    for (what, got, want) in [
        ("keypoints", &c.keypoints, "f32"),
        ("scores", &c.scores, "f32"),
        ("descriptors", &c.descriptors, "i8"),
    ] {
        if got != want {
            return Err(Error::unsupported(
                format!("{what} coding"),
                format!("{got:?}; this build reads {want:?}"),
            ));
        }
    }
    GlobalCoding::from_name(&c.global).ok_or_else(|| {
        Error::unsupported("global coding", format!("{:?}; this build reads f32 and f16", c.global))
    })
}

/// The tile table, names table and global matrix after the JSON ending at
/// `json_end`, once their lengths are checked to add up to the index's.
fn index_sections<'a>(
    index: &'a [u8],
    json: &IndexJson,
    json_end: usize,
    coding: GlobalCoding,
) -> Result<(&'a [u8], &'a [u8], &'a [u8])> {
    let g = json.model.global_dim;
    let tiles = json.tiles as u128;
    let table_len = tiles * RECORD_BYTES as u128;
    let globals_len = tiles * g as u128 * coding.value_bytes() as u128;
    let json_len = (json_end - 4) as u64;
    let want = 4 + u128::from(json_len) + table_len + u128::from(json.names_bytes) + globals_len;
    if want != index.len() as u128 {
        return Err(Error::bad_input(
            "index",
            format!("{} bytes, but its JSON describes {want}", index.len()),
        ));
    }
    // Every length fits: their sum is the index's length.
    let table = &index[json_end..json_end + table_len as usize];
    let names_end = json_end + table_len as usize + json.names_bytes as usize;
    let names = &index[json_end + table_len as usize..names_end];
    Ok((table, names, &index[names_end..]))
}

/// The tile table's records as entries and block spans, each record checked
/// ([`entry_of`], block lengths, blocks inside the blocks area).
fn read_tile_table(
    table: &[u8],
    names: &[u8],
    json: &IndexJson,
    h: &OnDiskHeader,
    limits: &BundleLimits,
) -> Result<TileTable> {
    let d = json.model.descriptor_dim;
    let blocks_end = h.blocks_offset + h.blocks_len;
    let inside = |s: &Span| s.offset >= h.blocks_offset && s.end().is_some_and(|e| e <= blocks_end);
    let mut entries = Vec::with_capacity(json.tiles as usize);
    let mut spans = Vec::with_capacity(json.tiles as usize);
    for (id, b) in table.chunks_exact(RECORD_BYTES).enumerate() {
        let r = OnDiskRecord::decode(&le(b, 0));
        let entry = entry_of(&r, id, json, names, limits)?;
        let what = label(id, &entry);
        let want = features_len(u64::from(r.keypoints), d);
        if u128::from(r.features.len) != want {
            return Err(Error::bad_input(
                what,
                format!(
                    "its features block has {} bytes, {} keypoints need {want}",
                    r.features.len, r.keypoints
                ),
            ));
        }
        for (kind, s) in [("features", &r.features), ("image", &r.image)] {
            if !inside(s) {
                return Err(Error::bad_input(
                    what,
                    format!(
                        "its {kind} block at {} (+{} bytes) lies outside the blocks {}..{blocks_end}",
                        s.offset, s.len, h.blocks_offset
                    ),
                ));
            }
        }
        entries.push(entry);
        spans.push((r.features, r.image));
    }
    Ok((entries, spans))
}

/// The global matrix as `f32`; `BadInput` naming the tile of a non-finite value.
fn decode_globals(
    global_bytes: &[u8],
    coding: GlobalCoding,
    g: usize,
    entries: &[TileEntry],
) -> Result<Vec<f32>> {
    let globals: Vec<f32> = match coding {
        GlobalCoding::F32 => f32s(global_bytes),
        GlobalCoding::F16 => global_bytes
            .chunks_exact(2)
            .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
            .collect(),
    };
    if let Some(bad) = globals.iter().position(|v| !v.is_finite()) {
        let id = bad / g;
        return Err(Error::bad_input(
            entries.get(id).map(|e| label(id, e)).unwrap_or_default(),
            "its global descriptor has a value that is not finite",
        ));
    }
    Ok(globals)
}

/// The on-disk record `r` of tile `id` as a loaded entry, its fields checked.
fn entry_of(
    r: &OnDiskRecord,
    id: usize,
    json: &IndexJson,
    names: &[u8],
    limits: &BundleLimits,
) -> Result<TileEntry> {
    let what = format!("tile {id}");
    let name = usize::try_from(r.name_offset)
        .ok()
        .and_then(|a| names.get(a..a.checked_add(r.name_len as usize)?))
        .ok_or_else(|| Error::bad_input(&what, "its name lies outside the names table"))?;
    let name = std::str::from_utf8(name)
        .map_err(|_| Error::bad_input(&what, "its name is not UTF-8"))?
        .to_owned();
    let what = format!("tile {id} ({name})");
    let region = json
        .regions
        .get(r.region as usize)
        .ok_or_else(|| {
            Error::bad_input(
                &what,
                format!("region {} of {} regions", r.region, json.regions.len()),
            )
        })?
        .clone();
    let crs = if r.epsg == 0 { Crs::LocalMetric } else { Crs::from_epsg(r.epsg).context(&what)? };
    let georef = TileGeoref {
        name,
        width: r.width,
        height: r.height,
        transform: GeoTransform {
            crs,
            origin_x: r.origin_x,
            origin_y: r.origin_y,
            pixel_width: r.pixel_width,
            pixel_height: r.pixel_height,
        },
    };
    georef.validate().context(&what)?;
    check_gsd(r.network_gsd_m).context(&what)?;
    if u64::from(r.keypoints) > limits.max_keypoints_per_tile {
        return Err(Error::limit(
            "keypoints",
            limits.max_keypoints_per_tile,
            u64::from(r.keypoints),
        )
        .context(&what));
    }
    let image_mime = mime_name(r.image_mime)
        .ok_or_else(|| Error::unsupported(&what, format!("image MIME code {}", r.image_mime)))?;
    Ok(TileEntry {
        region,
        georef,
        network_gsd_m: r.network_gsd_m,
        keypoints: r.keypoints as usize,
        image_mime: image_mime.into(),
    })
}

/// Refuses blocks that share bytes: a written bundle's never do, and
/// entries that share blocks would make a small file decode into gigabytes.
fn check_no_overlap(spans: &[(Span, Span)]) -> Result<()> {
    let mut all: Vec<(u64, u64, usize)> = spans
        .iter()
        .enumerate()
        .flat_map(|(id, (f, i))| [(f, id), (i, id)])
        .filter(|(s, _)| s.len > 0)
        .map(|(s, id)| (s.offset, s.offset + s.len, id))
        .collect();
    all.sort_unstable();
    if let Some(w) = all.windows(2).find(|w| w[1].0 < w[0].1) {
        return Err(Error::bad_input(
            "tiles",
            format!(
                "blocks of tile {} and tile {} overlap at byte {}: entries share bytes",
                w[0].2, w[1].2, w[1].0
            ),
        ));
    }
    Ok(())
}

/// [`check_repeated`] among tiles with identical georeferences, keypoint
/// counts and global descriptors (all in the index), the only ones that can
/// repeat: only their features blocks are read (a damaged one is left to fail
/// when it is used). Two images of one grid (two dates of an orthophoto)
/// differ in their global descriptors, so opening reads no block for them.
fn check_repeated_at_open(
    blocks: &Blocks,
    entries: &[TileEntry],
    globals: &[f32],
    global_dim: usize,
) -> Result<()> {
    let global = |id: usize| globals.get(id * global_dim..(id + 1) * global_dim).unwrap_or(&[]);
    let mut places: HashMap<(GeorefKey, usize, u64), Vec<usize>> = HashMap::new();
    for (id, e) in entries.iter().enumerate().filter(|(_, e)| e.keypoints > 0) {
        let key = (georef_key(&e.georef), e.keypoints, global_hash(global(id)));
        places.entry(key).or_default().push(id);
    }
    // Within a hash's group, the tiles whose descriptors hold the same bits.
    let mut shared: Vec<Vec<usize>> = Vec::new();
    for mut ids in places.into_values().filter(|ids| ids.len() > 1) {
        while let Some(&first) = ids.first() {
            let (same, rest): (Vec<usize>, Vec<usize>) =
                ids.iter().partition(|&&id| same_bits(global(id), global(first)));
            if same.len() > 1 {
                shared.push(same);
            }
            ids = rest;
        }
    }
    shared.sort_unstable();
    for ids in shared {
        let read: Vec<(usize, Arc<TileFeatures>)> = ids
            .into_iter()
            .filter_map(|id| Some((id, blocks.features(id, entries.get(id)?).ok()?)))
            .collect();
        check_repeated(read.iter().map(|(id, f)| {
            (*id, &entries[*id].georef, f.keypoints.as_slice(), f.descriptors.as_slice())
        }))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::tests::{assert_same_values, grid, model, record, tiling};
    use super::super::{upgrade_v1, v1, write_bundle, Counting};
    use super::*;
    use crate::ErrorKind;

    fn limits() -> BundleLimits {
        BundleLimits::default()
    }

    fn open_bytes(bytes: &[u8]) -> Result<Bundle> {
        Bundle::from_bytes(bytes, &limits())
    }

    fn header_of(bytes: &[u8]) -> OnDiskHeader {
        OnDiskHeader::decode(&le(bytes, 0)).unwrap()
    }

    /// Offset in `bytes` of tile `id`'s record.
    fn record_at(bytes: &[u8], id: usize) -> usize {
        let at = header_of(bytes).index_offset as usize;
        at + 4 + u32_at(bytes, at) as usize + id * RECORD_BYTES
    }

    /// Recomputes the index checksum and the header after an edit of the index.
    fn reseal(bytes: &mut [u8]) {
        let mut h = header_of(bytes);
        h.index_crc32 = crc32fast::hash(&bytes[h.index_offset as usize..]);
        put(bytes, 0, &h.encode());
    }

    fn edit_record(bytes: &[u8], id: usize, edit: impl FnOnce(&mut OnDiskRecord)) -> Vec<u8> {
        let mut out = bytes.to_vec();
        let at = record_at(&out, id);
        let mut r = OnDiskRecord::decode(&le(&out, at));
        edit(&mut r);
        put(&mut out, at, &r.encode());
        reseal(&mut out);
        out
    }

    #[test]
    fn v2_round_trip_equals_v1_loaded_values() {
        let recs = grid(7);
        let old = open_bytes(&v1::write(&model(), &tiling(), &recs).unwrap()).unwrap();
        let new = open_bytes(&write_coded(&recs, GlobalCoding::F32)).unwrap();
        assert_eq!((old.version(), new.version()), (1, 2));
        assert_same_values(&old, &new);
        assert_eq!(new.regions(), ["r".to_string(), "s".to_string()]);
        for (id, r) in recs.iter().enumerate() {
            assert_eq!(new.georef(id), Some(&r.georef));
            assert_eq!(new.global(id), Some(r.global.as_slice()));
            assert_eq!(new.entry(id).unwrap().image_mime, r.image_mime);
            assert_eq!(new.entry(id).unwrap().region, r.region);
            assert_eq!(new.features(id).unwrap().keypoints, r.keypoints);
            assert_eq!(new.image(id).unwrap(), r.image);
        }
        assert!(new.verify().is_ok());
    }

    #[test]
    fn opening_reads_only_the_header_and_the_index() {
        let bytes = write_bundle(&model(), &tiling(), &grid(20)).unwrap();
        let h = header_of(&bytes);
        let src = Arc::new(Counting::new(bytes.clone()));
        let b = Bundle::open(Box::new(src.clone()), &limits()).unwrap();
        assert_eq!(b.len(), 20);
        assert!(src.bytes_read() <= HEADER_BYTES + h.index_len, "{} bytes", src.bytes_read());
        assert_eq!(src.reads(), 2);
        src.reset();
        b.features(5).unwrap();
        let r = OnDiskRecord::decode(&le(&bytes, record_at(&bytes, 5)));
        assert_eq!((src.bytes_read(), src.reads()), (r.features.len, 1));
        b.features(5).unwrap();
        assert_eq!(src.reads(), 1, "a cached tile is not read again");
    }

    #[test]
    fn every_damaged_block_names_its_tile_and_spares_the_others() {
        let recs = grid(6);
        let bytes = write_bundle(&model(), &tiling(), &recs).unwrap();
        let good = open_bytes(&bytes).unwrap();
        for id in 0..recs.len() {
            let r = OnDiskRecord::decode(&le(&bytes, record_at(&bytes, id)));
            for (kind, span) in [("features", r.features), ("image", r.image)] {
                let mut bad = bytes.clone();
                bad[(span.offset + span.len / 2) as usize] ^= 0x10;
                let b = open_bytes(&bad).unwrap();
                let e = if kind == "features" {
                    b.features(id).unwrap_err()
                } else {
                    b.image(id).unwrap_err()
                };
                assert_eq!(e.kind(), ErrorKind::BadInput);
                let want = format!("tile {id} (t@{id}): {kind} block checksum mismatch");
                assert!(e.to_string().contains(&want), "{e}");
                assert!(b.verify().unwrap_err().to_string().contains(&want));
                for other in (0..recs.len()).filter(|&o| o != id) {
                    assert_eq!(b.features(other).unwrap(), good.features(other).unwrap());
                    assert_eq!(b.image(other).unwrap(), good.image(other).unwrap());
                }
                if kind == "image" {
                    assert_eq!(b.features(id).unwrap(), good.features(id).unwrap());
                } else {
                    assert_eq!(b.image(id).unwrap(), good.image(id).unwrap());
                }
            }
        }
    }

    #[test]
    fn truncation_at_every_fiftieth_is_a_clear_error() {
        let bytes = write_bundle(&model(), &tiling(), &grid(12)).unwrap();
        for k in 0..50 {
            let cut = bytes.len() * k / 50;
            let e = open_bytes(&bytes[..cut]).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::BadInput, "cut {cut}: {e}");
            assert!(e.to_string().contains("truncated"), "cut {cut}: {e}");
        }
        // A small bundle, every cut: never a panic.
        let small = write_bundle(&model(), &tiling(), &[record("a", 2)]).unwrap();
        for cut in 0..small.len() {
            assert!(open_bytes(&small[..cut]).is_err(), "cut {cut}");
        }
    }

    #[test]
    fn every_flipped_byte_is_caught_at_open_or_when_its_block_is_read() {
        let bytes = write_bundle(&model(), &tiling(), &grid(3)).unwrap();
        for at in 0..bytes.len() {
            let mut b = bytes.clone();
            b[at] ^= 0x5a;
            let caught = open_bytes(&b).and_then(|b| b.verify());
            assert!(caught.is_err(), "flip at {at}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(open_bytes(&longer).unwrap_err().to_string().contains("follow the index"));
    }

    #[test]
    fn a_v1_file_still_opens_from_any_source() {
        let recs = grid(4);
        let old = v1::write(&model(), &tiling(), &recs).unwrap();
        let a = open_bytes(&old).unwrap();
        let b = Bundle::open(Box::new(old.clone()), &limits()).unwrap();
        assert_eq!((a.version(), b.version()), (1, 1));
        assert_same_values(&a, &b);
        let small = BundleLimits { max_bytes: old.len() as u64 - 1, ..limits() };
        let e = Bundle::open(Box::new(old), &small).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Limits);
    }

    #[test]
    fn upgrade_v1_output_opens_and_equals() {
        let recs = grid(9);
        let old_bytes = v1::write(&model(), &tiling(), &recs).unwrap();
        let upgraded = upgrade_v1(&old_bytes).unwrap();
        let (old, new) = (open_bytes(&old_bytes).unwrap(), open_bytes(&upgraded).unwrap());
        assert_eq!(new.version(), 2);
        assert_same_values(&old, &new);
        assert_eq!(upgraded, write_coded(&recs, GlobalCoding::F32));
        assert!(upgrade_v1(&upgraded).is_err(), "a version-2 file is not upgraded again");
    }

    #[test]
    fn the_cache_respects_its_budget_and_rereads_equal_values() {
        let recs = grid(10);
        let bytes = write_bundle(&model(), &tiling(), &recs).unwrap();
        let reference = open_bytes(&bytes).unwrap();
        let one = reference.features(0).unwrap().heap_bytes();
        let budget = one * 5 / 2;
        let src = Arc::new(Counting::new(bytes));
        let small = BundleLimits { cache_bytes: budget, ..limits() };
        let b = Bundle::open(Box::new(src.clone()), &small).unwrap();
        src.reset();
        for round in 0..2 {
            for id in 0..recs.len() {
                assert_eq!(b.features(id).unwrap(), reference.features(id).unwrap(), "{round}");
                let s = b.cache_stats();
                assert!(s.bytes <= budget, "{s:?}");
            }
        }
        let s = b.cache_stats();
        assert!(s.evictions > 0 && s.entries >= 1 && s.budget_bytes == budget, "{s:?}");
        assert!(src.reads() > recs.len() as u64, "evicted tiles are read again");
        // Nothing cached: every use reads.
        let none =
            Bundle::open(Box::new(src.clone()), &BundleLimits { cache_bytes: 0, ..limits() })
                .unwrap();
        src.reset();
        none.features(1).unwrap();
        none.features(1).unwrap();
        assert_eq!((src.reads(), none.cache_stats().entries), (2, 0));
    }

    #[test]
    fn duplicate_tiles_are_refused_in_v2_too() {
        let a = record("a", 4);
        let mut twin = a.clone();
        twin.georef.name = "a-copy".into();
        let e = write_bundle(&model(), &tiling(), &[a.clone(), twin.clone()]).unwrap_err();
        assert!(e.to_string().contains("tile 0 (a) and tile 1 (a-copy)"), "{e}");
        // Without keypoints, or elsewhere, the same features are no repeat.
        let (mut e0, mut e1) = (record("e0", 0), record("e1", 0));
        e1.image = vec![9];
        e0.global[0] = 0.5;
        write_bundle(&model(), &tiling(), &[e0, e1]).unwrap();
        twin.georef.transform.origin_x += 100.0;
        let bytes = write_bundle(&model(), &tiling(), &[a.clone(), twin]).unwrap();
        assert!(open_bytes(&bytes).is_ok());
        // A file whose index puts the twin at the same place is refused at open.
        let moved = edit_record(&bytes, 1, |r| r.origin_x = a.georef.transform.origin_x);
        let e = open_bytes(&moved).unwrap_err();
        assert!(e.to_string().contains("same imagery"), "{e}");
    }

    fn write_coded(recs: &[TileInput], coding: GlobalCoding) -> Vec<u8> {
        let sink = std::io::Cursor::new(Vec::new());
        let mut w = BundleWriter::new(sink, &model(), &tiling()).unwrap().global_coding(coding);
        recs.iter().for_each(|r| {
            w.add_tile(r).unwrap();
        });
        w.finish().unwrap().into_inner()
    }

    #[test]
    fn f16_globals_round_trip_within_1e_3() {
        let recs = grid(8);
        let half = write_bundle(&model(), &tiling(), &recs).unwrap();
        let full = write_coded(&recs, GlobalCoding::F32);
        let (hb, fb) = (open_bytes(&half).unwrap(), open_bytes(&full).unwrap());
        assert_eq!(
            (hb.global_coding(), fb.global_coding()),
            (GlobalCoding::F16, GlobalCoding::F32)
        );
        let worst =
            hb.globals().iter().zip(fb.globals()).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(worst < 1e-3, "{worst}");
        let g = model().global_dim;
        assert_eq!(full.len() - half.len(), recs.len() * g * 2);
        for id in 0..recs.len() {
            assert_eq!(hb.features(id).unwrap(), fb.features(id).unwrap());
        }
        let mut big = record("big", 1);
        big.global[0] = 1e6;
        let mut w = BundleWriter::new(std::io::Cursor::new(Vec::new()), &model(), &tiling())
            .unwrap()
            .global_coding(GlobalCoding::F16);
        assert!(w.add_tile(&big).unwrap_err().to_string().contains("does not fit f16"));
    }

    #[test]
    fn a_lying_index_is_refused_by_field() {
        let bytes = write_bundle(&model(), &tiling(), &grid(3)).unwrap();
        let check = |bytes: Vec<u8>, want: &str| {
            let e = open_bytes(&bytes).unwrap_err().to_string();
            assert!(e.contains(want), "want {want:?}: {e}");
        };
        check(edit_record(&bytes, 1, |r| r.keypoints += 1), "tile 1 (t@1): its features block");
        check(
            edit_record(&bytes, 2, |r| r.image.offset = 1 << 40),
            "tile 2 (t@2): its image block",
        );
        check(edit_record(&bytes, 2, |r| r.image.offset = 0), "outside the blocks");
        let f0 = OnDiskRecord::decode(&le(&bytes, record_at(&bytes, 0))).features;
        check(edit_record(&bytes, 1, |r| r.features.offset = f0.offset), "overlap");
        check(edit_record(&bytes, 0, |r| r.region = 7), "region 7 of 2");
        check(edit_record(&bytes, 0, |r| r.name_len = 1 << 20), "names table");
        check(edit_record(&bytes, 0, |r| r.pixel_width = -1.0), "tile 0 (t@0)");
        check(edit_record(&bytes, 0, |r| r.network_gsd_m = f64::NAN), "network_gsd_m");
        let e = open_bytes(&edit_record(&bytes, 0, |r| r.epsg = 1234)).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
        let e = open_bytes(&edit_record(&bytes, 0, |r| r.image_mime = 9)).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
        for small in [
            BundleLimits { max_keypoints_per_tile: 3, ..limits() },
            BundleLimits { max_tiles: 2, ..limits() },
            BundleLimits { max_index_bytes: 100, ..limits() },
            BundleLimits { max_header_bytes: 100, ..limits() },
            BundleLimits { max_descriptor_dim: 4, ..limits() },
        ] {
            let e = Bundle::from_bytes(&bytes, &small).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::Limits, "{small:?}: {e}");
        }
        // Index JSON that names an unknown coding.
        let h = header_of(&bytes);
        let at = h.index_offset as usize;
        let j = u32_at(&bytes, at) as usize;
        let text = String::from_utf8(bytes[at + 4..at + 4 + j].to_vec()).unwrap();
        let other = text.replace("\"descriptors\":\"i8\"", "\"descriptors\":\"u4\"");
        assert_eq!(other.len(), text.len());
        let mut b = bytes.clone();
        b[at + 4..at + 4 + j].copy_from_slice(other.as_bytes());
        reseal(&mut b);
        let e = open_bytes(&b).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Unsupported, "{e}");
        assert!(e.to_string().contains("descriptors coding"), "{e}");
    }

    #[cfg(not(target_arch = "wasm32"))]
    #[test]
    fn a_file_is_written_streaming_and_opened_lazily() {
        let recs = grid(5);
        let path = std::env::temp_dir().join(format!("skyloc-v2-{}.skyb", std::process::id()));
        let file = std::fs::File::create(&path).unwrap();
        let mut w = BundleWriter::new(file, &model(), &tiling()).unwrap();
        recs.iter().for_each(|r| {
            w.add_tile(r).unwrap();
        });
        drop(w.finish().unwrap());
        let from_file = Bundle::open_path(&path, &limits()).unwrap();
        let in_memory = open_bytes(&std::fs::read(&path).unwrap()).unwrap();
        assert_same_values(&from_file, &in_memory);
        std::fs::remove_file(&path).unwrap();
        let e = Bundle::open_path(&path, &limits()).unwrap_err();
        assert!(e.to_string().contains(&path.display().to_string()), "{e}");
    }

    #[test]
    fn the_writer_starts_at_the_sinks_position() {
        let recs = grid(2);
        let mut sink = std::io::Cursor::new(b"prefix".to_vec());
        sink.seek(SeekFrom::End(0)).unwrap();
        let mut w = BundleWriter::new(sink, &model(), &tiling()).unwrap();
        recs.iter().for_each(|r| {
            w.add_tile(r).unwrap();
        });
        let out = w.finish().unwrap().into_inner();
        assert_eq!(&out[..6], b"prefix");
        assert_eq!(out[6..], write_bundle(&model(), &tiling(), &recs).unwrap());
    }
}

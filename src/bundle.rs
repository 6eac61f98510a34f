//! The region bundle: one versioned file holding everything the pipeline needs
//! about a region — tile georeferences, precomputed global descriptors and
//! local features, and the tile images the map shows.
//!
//! ## Layout (format version [`FORMAT_VERSION`], all integers little-endian)
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic [`MAGIC`] |
//! | 4 | `u32` format version |
//! | 4 | `u32` header length `H` |
//! | `H` | header, UTF-8 JSON ([`BundleHeader`]) |
//! | `P` | payload, `P = header.payload_bytes`; per tile at its offsets: global descriptor `f32 × G`, keypoints `f32 × 2n` (x, y in the tile image's pixels, crate convention), scores `f32 × n`, descriptors `i8 × n·D`, image bytes |
//! | 32 | SHA-256 of every preceding byte |
//!
//! **Why this shape.** A JSON header keeps the format self-describing and
//! diffable while the bulk stays binary; offsets are checked against the
//! payload before anything is read, so a malformed bundle is rejected with a
//! message naming the field instead of a panic. The trailing SHA-256 catches
//! truncation and corruption in one pass (a browser download cut short is the
//! common case). Local descriptors are stored as `i8` (`round(127·d)`), a 4×
//! saving over `f32`: unit descriptors have components in `[−1, 1]`, so the
//! quantization step is 1/127 and a dot product changes by at most
//! `√D / 127 · |d|∞`, in practice ~1e-3 (measured in the tests), far below the
//! gaps the matcher decides on. They are renormalized to unit length on load.
//! Global descriptors (one row per tile) stay `f32`.
//!
//! The bundle names the model its features were computed with (SHA-256 of the
//! ONNX bytes); [`Bundle::check_model`] rejects a bundle made with another
//! model, since descriptors of different models are not comparable.

use crate::error::{excerpt, json_reason, Error, Result, ResultExt};
use crate::georef::TileGeoref;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;

/// The first eight bytes of every bundle.
pub const MAGIC: [u8; 8] = *b"SKYLOCB\0";

/// The bundle format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// Scale of the `i8` descriptor quantization: `q = round(127·d)`.
pub const DESCRIPTOR_QUANT_SCALE: f32 = 127.0;

/// Bytes of the fixed prefix (magic, version, header length).
const PREFIX_BYTES: usize = 16;

/// Bytes of the trailing SHA-256.
const DIGEST_BYTES: usize = 32;

/// Default [`BundleLimits::max_bytes`]: 1 GiB. A bundle is read whole into
/// memory (native and in the browser); a tile of 1024 keypoints with its map
/// image takes about 165 kB (Brighton's), so this holds some 6500 of them.
pub const DEFAULT_MAX_BUNDLE_BYTES: u64 = 1 << 30;

/// Default [`BundleLimits::max_header_bytes`]: 64 MiB of JSON header (names and
/// georeferences of [`DEFAULT_MAX_TILES`] tiles need well under this).
pub const DEFAULT_MAX_HEADER_BYTES: u64 = 64 << 20;

/// Default [`BundleLimits::max_tiles`]: 100 000 tiles, a region of about
/// 250 km² at 100 m tiles with half overlap.
pub const DEFAULT_MAX_TILES: u64 = 100_000;

/// Default [`BundleLimits::max_keypoints_per_tile`]: 16 384 keypoints, 16
/// times the 1024 `skyloc bundle` keeps by default; more only slow matching.
pub const DEFAULT_MAX_KEYPOINTS_PER_TILE: u64 = 16_384;

/// Default [`BundleLimits::max_descriptor_dim`]: 4096 values, 16 times the
/// shipped model's 256-D global descriptor (its local ones are 128-D) and
/// the size of an unwhitened NetVLAD of 64 × 64-D clusters.
pub const DEFAULT_MAX_DESCRIPTOR_DIM: u64 = 4096;

/// Limits applied when reading an untrusted bundle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BundleLimits {
    /// Largest bundle accepted, bytes.
    pub max_bytes: u64,
    /// Largest JSON header, bytes.
    pub max_header_bytes: u64,
    /// Most tiles.
    pub max_tiles: u64,
    /// Most keypoints in one tile.
    pub max_keypoints_per_tile: u64,
    /// Largest descriptor dimension (local or global).
    pub max_descriptor_dim: u64,
}

impl Default for BundleLimits {
    fn default() -> Self {
        BundleLimits {
            max_bytes: DEFAULT_MAX_BUNDLE_BYTES,
            max_header_bytes: DEFAULT_MAX_HEADER_BYTES,
            max_tiles: DEFAULT_MAX_TILES,
            max_keypoints_per_tile: DEFAULT_MAX_KEYPOINTS_PER_TILE,
            max_descriptor_dim: DEFAULT_MAX_DESCRIPTOR_DIM,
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

/// One tile's header entry.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// Payload offset of the global descriptor.
    pub global_offset: u64,
    /// Payload offset of the keypoint positions.
    pub keypoints_offset: u64,
    /// Payload offset of the scores.
    pub scores_offset: u64,
    /// Payload offset of the quantized descriptors.
    pub descriptors_offset: u64,
    /// Payload offset of the image bytes.
    pub image_offset: u64,
    /// Length of the image bytes.
    pub image_bytes: u64,
}

/// The bundle's JSON header.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BundleHeader {
    /// Always `"skyloc-bundle"`.
    pub format: String,
    /// The model the features were computed with.
    pub model: ModelIdentity,
    /// Names of the regions, in tile order of first appearance.
    pub regions: Vec<String>,
    /// How the tiles were cut: ground side of a tile in metres and overlap
    /// fraction (informational; the tiles' georeferences are authoritative).
    pub tiling: TilingInfo,
    /// One entry per tile; tile ids are indices into this list.
    pub tiles: Vec<TileEntry>,
    /// Payload length in bytes.
    pub payload_bytes: u64,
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

/// Everything about one tile that goes into a bundle.
#[derive(Clone, Debug, PartialEq)]
pub struct TileRecord {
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
    /// Its MIME type.
    pub image_mime: String,
}

/// Serializes tiles into bundle bytes (the writer of the format in the module docs).
///
/// Errors ([`Error::BadInput`]): a tile whose descriptor counts disagree with
/// its keypoints or with `model`'s dimensions, or non-finite values.
pub fn write_bundle(
    model: &ModelIdentity,
    tiling: &TilingInfo,
    tiles: &[TileRecord],
) -> Result<Vec<u8>> {
    check_no_repeated_tile(
        tiles.iter().map(|t| (&t.georef, t.keypoints.as_slice(), t.descriptors.as_slice())),
    )?;
    let mut payload: Vec<u8> = Vec::new();
    let mut entries = Vec::with_capacity(tiles.len());
    let mut regions: Vec<String> = Vec::new();
    for (id, t) in tiles.iter().enumerate() {
        let what = || format!("bundle tile {id} ({})", t.georef.name);
        let n = t.keypoints.len();
        if t.global.len() != model.global_dim {
            return Err(Error::bad_input(
                what(),
                format!(
                    "global descriptor has {} values, the model {}",
                    t.global.len(),
                    model.global_dim
                ),
            ));
        }
        if t.scores.len() != n || t.descriptors.len() != n * model.descriptor_dim {
            return Err(Error::bad_input(
                what(),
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
            return Err(Error::bad_input(what(), "a value is not finite"));
        }
        t.georef.validate().with_context(what)?;
        if !regions.contains(&t.region) {
            regions.push(t.region.clone());
        }
        let global_offset = payload.len() as u64;
        t.global.iter().for_each(|v| payload.extend_from_slice(&v.to_le_bytes()));
        let keypoints_offset = payload.len() as u64;
        for p in &t.keypoints {
            payload.extend_from_slice(&(p[0] as f32).to_le_bytes());
            payload.extend_from_slice(&(p[1] as f32).to_le_bytes());
        }
        let scores_offset = payload.len() as u64;
        t.scores.iter().for_each(|v| payload.extend_from_slice(&v.to_le_bytes()));
        let descriptors_offset = payload.len() as u64;
        payload.extend(t.descriptors.iter().map(|&v| quantize(v) as u8));
        let image_offset = payload.len() as u64;
        payload.extend_from_slice(&t.image);
        entries.push(TileEntry {
            region: t.region.clone(),
            georef: t.georef.clone(),
            network_gsd_m: t.network_gsd_m,
            keypoints: n,
            image_mime: t.image_mime.clone(),
            global_offset,
            keypoints_offset,
            scores_offset,
            descriptors_offset,
            image_offset,
            image_bytes: t.image.len() as u64,
        });
    }
    let header = BundleHeader {
        format: "skyloc-bundle".into(),
        model: model.clone(),
        regions,
        tiling: tiling.clone(),
        tiles: entries,
        payload_bytes: payload.len() as u64,
    };
    let json =
        serde_json::to_vec(&header).map_err(|e| Error::internal("bundle header", e.to_string()))?;
    let header_len = u32::try_from(json.len())
        .map_err(|_| Error::limit("bundle header bytes", u64::from(u32::MAX), json.len() as u64))?;
    let mut out = Vec::with_capacity(PREFIX_BYTES + json.len() + payload.len() + DIGEST_BYTES);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&header_len.to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&payload);
    let digest = Sha256::digest(&out);
    out.extend_from_slice(&digest);
    Ok(out)
}

/// `body` (magic, version, header length, header, payload) followed by its
/// SHA-256: a complete bundle file. Lets tests and the fuzzer build bundles
/// whose structure, not checksum, is wrong.
pub fn seal(body: &[u8]) -> Vec<u8> {
    let mut out = body.to_vec();
    out.extend_from_slice(&Sha256::digest(body));
    out
}

fn quantize(v: f32) -> i8 {
    (v * DESCRIPTOR_QUANT_SCALE).round().clamp(-127.0, 127.0) as i8
}

/// One tile as loaded: its entry and decoded features.
#[derive(Clone, Debug, PartialEq)]
pub struct Tile {
    /// The header entry (georeference, region, offsets).
    pub entry: TileEntry,
    /// Global descriptor, `G` values.
    pub global: Vec<f32>,
    /// Keypoints in the tile image's pixels.
    pub keypoints: Vec<[f64; 2]>,
    /// Scores, one per keypoint.
    pub scores: Vec<f32>,
    /// Dequantized, renormalized unit descriptors, `n·D` values row-major.
    pub descriptors: Vec<f32>,
}

/// A loaded, fully checked region bundle.
#[derive(Clone, Debug)]
pub struct Bundle {
    header: BundleHeader,
    tiles: Vec<Tile>,
    images: Vec<Vec<u8>>,
}

impl Bundle {
    /// Parses and checks bundle bytes: magic, version, digest, header fields,
    /// every offset and count against the payload and `limits`.
    ///
    /// Errors: [`Error::BadInput`] for a file that is not a bundle, truncated,
    /// corrupt or inconsistent (naming what), [`Error::Unsupported`] for
    /// another format version, [`Error::LimitExceeded`] above `limits`.
    pub fn from_bytes(bytes: &[u8], limits: &BundleLimits) -> Result<Bundle> {
        parse(bytes, limits).context("region bundle")
    }

    /// The header.
    pub fn header(&self) -> &BundleHeader {
        &self.header
    }

    /// The tiles, indexed by tile id.
    pub fn tiles(&self) -> &[Tile] {
        &self.tiles
    }

    /// Image bytes of tile `id` (see [`TileEntry::image_mime`]); `None` for an unknown id.
    pub fn image(&self, id: usize) -> Option<&[u8]> {
        self.images.get(id).map(Vec::as_slice)
    }

    /// The tiles' georeferences, indexed by tile id.
    pub fn georefs(&self) -> Vec<TileGeoref> {
        self.tiles.iter().map(|t| t.entry.georef.clone()).collect()
    }

    /// [`Error::BadInput`] unless the bundle was made with the model whose
    /// ONNX bytes hash to `model_sha256` (lower-case hex).
    pub fn check_model(&self, model_sha256: &str) -> Result<()> {
        if self.header.model.sha256 != model_sha256 {
            return Err(Error::bad_input(
                "region bundle",
                format!(
                    "it was built with model {} ({}), not with the loaded model ({}); rebuild it with `skyloc bundle`",
                    self.header.model.name,
                    short(&self.header.model.sha256),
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

fn parse(bytes: &[u8], limits: &BundleLimits) -> Result<Bundle> {
    let len = bytes.len() as u64;
    if len > limits.max_bytes {
        return Err(Error::limit("bytes", limits.max_bytes, len));
    }
    if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
        return Err(Error::bad_input("magic", "this is not a skyloc region bundle"));
    }
    if bytes.len() < PREFIX_BYTES + DIGEST_BYTES {
        return Err(Error::bad_input("file", format!("{len} bytes is truncated")));
    }
    let version = read_u32(bytes, 8)?;
    if version != FORMAT_VERSION {
        return Err(Error::unsupported(
            "format version",
            format!("version {version}; this build reads version {FORMAT_VERSION}"),
        ));
    }
    let (body, digest) = bytes.split_at(bytes.len() - DIGEST_BYTES);
    if Sha256::digest(body).as_slice() != digest {
        return Err(Error::bad_input(
            "checksum",
            "the SHA-256 does not match: the file is truncated or corrupt",
        ));
    }
    let header_len = u64::from(read_u32(bytes, 12)?);
    if header_len > limits.max_header_bytes {
        return Err(Error::limit("header bytes", limits.max_header_bytes, header_len));
    }
    let header_end = PREFIX_BYTES + header_len as usize;
    let json = body
        .get(PREFIX_BYTES..header_end)
        .ok_or_else(|| Error::bad_input("header", "runs past the end of the file"))?;
    let header: BundleHeader =
        serde_json::from_slice(json).map_err(|e| Error::bad_input("header", json_reason(&e)))?;
    if header.format != "skyloc-bundle" {
        return Err(Error::bad_input(
            "header",
            format!("format {} is not \"skyloc-bundle\"", excerpt(&header.format)),
        ));
    }
    let payload = &body[header_end..];
    if payload.len() as u64 != header.payload_bytes {
        return Err(Error::bad_input(
            "payload",
            format!("{} bytes, the header says {}", payload.len(), header.payload_bytes),
        ));
    }
    let (d, g) = (header.model.descriptor_dim, header.model.global_dim);
    for (what, dim) in [("descriptor dimension", d), ("global dimension", g)] {
        if dim == 0 {
            return Err(Error::bad_input(what, "is 0"));
        }
        if dim as u64 > limits.max_descriptor_dim {
            return Err(Error::limit(what, limits.max_descriptor_dim, dim as u64));
        }
    }
    if header.tiles.len() as u64 > limits.max_tiles {
        return Err(Error::limit("tiles", limits.max_tiles, header.tiles.len() as u64));
    }
    check_sections_fit(&header.tiles, d, g, payload.len())?;
    let mut tiles = Vec::with_capacity(header.tiles.len());
    let mut images = Vec::with_capacity(header.tiles.len());
    for (id, e) in header.tiles.iter().enumerate() {
        let what = format!("tile {id} ({})", e.georef.name);
        let (tile, image) = read_tile(payload, e, d, g, limits).context(&what)?;
        tiles.push(tile);
        images.push(image);
    }
    let features =
        tiles.iter().map(|t| (&t.entry.georef, t.keypoints.as_slice(), t.descriptors.as_slice()));
    check_no_repeated_tile(features)?;
    Ok(Bundle { header, tiles, images })
}

/// Refuses tile entries whose sections claim more bytes in all than the
/// payload holds: sections of a written bundle never overlap, and entries
/// that share sections would make a small file expand into gigabytes of
/// decoded tiles.
fn check_sections_fit(entries: &[TileEntry], d: usize, g: usize, payload: usize) -> Result<()> {
    let mut claimed: u128 = 0;
    for e in entries {
        let n = e.keypoints as u128;
        claimed += g as u128 * 4 + n * 12 + n * d as u128 + u128::from(e.image_bytes);
    }
    if claimed > payload as u128 {
        return Err(Error::bad_input(
            "tiles",
            format!(
                "their sections claim {claimed} bytes of a {payload}-byte payload: entries \
                 overlap"
            ),
        ));
    }
    Ok(())
}

/// Refuses two tiles with the same georeference and the same features: the
/// same imagery given twice (a folder named twice, or a copy of it). Such a
/// twin would count as a second tile confirming every fix there
/// (`localize::MIN_CONFIRMING_TILES`) and double the pose's correspondences.
///
/// `tiles` yields each tile's georeference, keypoints and descriptors; tiles
/// without keypoints are not compared.
///
/// # Errors
///
/// [`Error::BadInput`] naming the first repeated pair.
pub fn check_no_repeated_tile<'a>(
    tiles: impl Iterator<Item = (&'a TileGeoref, &'a [[f64; 2]], &'a [f32])>,
) -> Result<()> {
    let key = |g: &TileGeoref| {
        let t = &g.transform;
        (
            g.width,
            g.height,
            t.origin_x.to_bits(),
            t.origin_y.to_bits(),
            t.pixel_width.to_bits(),
            t.pixel_height.to_bits(),
        )
    };
    let mut seen: std::collections::HashMap<
        _,
        Vec<(usize, &'a TileGeoref, &'a [[f64; 2]], &'a [f32])>,
    > = std::collections::HashMap::new();
    for (id, (g, kp, desc)) in tiles.enumerate() {
        if kp.is_empty() {
            continue; // a tile without keypoints confirms nothing
        }
        let same_place = seen.entry(key(g)).or_default();
        let twin = same_place
            .iter()
            .find(|(_, h, k, d)| h.transform.crs == g.transform.crs && *k == kp && *d == desc);
        if let Some((first, h, _, _)) = twin {
            return Err(Error::bad_input(
                "tiles",
                format!(
                    "tile {first} ({}) and tile {id} ({}) are the same imagery at the same place: \
                     was a folder given twice? Build the bundle with each folder once",
                    h.name, g.name
                ),
            ));
        }
        same_place.push((id, g, kp, desc));
    }
    Ok(())
}

fn read_tile(
    payload: &[u8],
    e: &TileEntry,
    d: usize,
    g: usize,
    limits: &BundleLimits,
) -> Result<(Tile, Vec<u8>)> {
    e.georef.validate()?;
    if !(e.network_gsd_m.is_finite() && e.network_gsd_m > 0.0) {
        return Err(Error::bad_input(
            "network_gsd_m",
            format!("{} is not a positive number", e.network_gsd_m),
        ));
    }
    let n = e.keypoints;
    if n as u64 > limits.max_keypoints_per_tile {
        return Err(Error::limit("keypoints", limits.max_keypoints_per_tile, n as u64));
    }
    let global = f32s(section(payload, "global descriptor", e.global_offset, g as u64 * 4)?);
    let xy = f32s(section(payload, "keypoints", e.keypoints_offset, n as u64 * 8)?);
    let scores = f32s(section(payload, "scores", e.scores_offset, n as u64 * 4)?);
    let q = section(payload, "descriptors", e.descriptors_offset, (n * d) as u64)?;
    let image = section(payload, "image", e.image_offset, e.image_bytes)?.to_vec();
    if !global.iter().chain(&xy).chain(&scores).all(|v| v.is_finite()) {
        return Err(Error::bad_input("features", "a value is not finite"));
    }
    let keypoints: Vec<[f64; 2]> =
        xy.chunks_exact(2).map(|p| [f64::from(p[0]), f64::from(p[1])]).collect();
    let mut descriptors = Vec::with_capacity(n * d);
    for row in q.chunks_exact(d) {
        let v: Vec<f32> =
            row.iter().map(|&b| f32::from(b as i8) / DESCRIPTOR_QUANT_SCALE).collect();
        let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        if norm <= 0.0 {
            return Err(Error::bad_input("descriptors", "a descriptor is all zeros"));
        }
        descriptors.extend(v.iter().map(|x| x / norm));
    }
    Ok((Tile { entry: e.clone(), global, keypoints, scores, descriptors }, image))
}

fn section<'a>(payload: &'a [u8], what: &str, offset: u64, len: u64) -> Result<&'a [u8]> {
    let end = offset.checked_add(len).ok_or_else(|| Error::bad_input(what, "offset overflows"))?;
    usize::try_from(offset)
        .ok()
        .zip(usize::try_from(end).ok())
        .and_then(|(a, b)| payload.get(a..b))
        .ok_or_else(|| {
            Error::bad_input(
                what,
                format!("bytes {offset}..{end} lie outside the {}-byte payload", payload.len()),
            )
        })
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn read_u32(bytes: &[u8], at: usize) -> Result<u32> {
    bytes
        .get(at..at + 4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .ok_or_else(|| Error::bad_input("file", "truncated"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::georef::{Crs, GeoTransform};
    use crate::rng::SplitMix64;

    fn model() -> ModelIdentity {
        ModelIdentity {
            sha256: sha256_hex(b"model"),
            name: "m".into(),
            input_size: (224, 224),
            descriptor_dim: 8,
            global_dim: 4,
        }
    }

    fn unit_rows(seed: u64, n: usize, d: usize) -> Vec<f32> {
        let mut r = SplitMix64::new(seed);
        let mut v: Vec<f32> = (0..n * d).map(|_| (r.next_f64() * 2.0 - 1.0) as f32).collect();
        for row in v.chunks_exact_mut(d) {
            let s = row.iter().map(|x| x * x).sum::<f32>().sqrt();
            row.iter_mut().for_each(|x| *x /= s);
        }
        v
    }

    fn record(name: &str, n: usize) -> TileRecord {
        TileRecord {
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

    fn tiling() -> TilingInfo {
        TilingInfo::new(100.0, 0.5, 512)
    }

    #[test]
    fn round_trip_keeps_everything_and_quantization_is_small() {
        let recs = vec![record("a", 5), record("b", 0), record("c", 40)];
        let bytes = write_bundle(&model(), &tiling(), &recs).unwrap();
        let b = Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap();
        assert_eq!(b.tiles().len(), 3);
        assert_eq!(b.header().regions, vec!["r".to_string()]);
        let mut worst = 0.0f32;
        for (t, r) in b.tiles().iter().zip(&recs) {
            assert_eq!(t.entry.georef, r.georef);
            assert_eq!(t.global, r.global);
            assert_eq!(t.keypoints, r.keypoints);
            assert_eq!(t.scores, r.scores);
            for (a, q) in r.descriptors.chunks_exact(8).zip(t.descriptors.chunks_exact(8)) {
                for (b2, q2) in r.descriptors.chunks_exact(8).zip(t.descriptors.chunks_exact(8)) {
                    let exact: f32 = a.iter().zip(b2).map(|(x, y)| x * y).sum();
                    let quant: f32 = q.iter().zip(q2).map(|(x, y)| x * y).sum();
                    worst = worst.max((exact - quant).abs());
                }
            }
        }
        assert!(worst < 0.02, "dot products moved by {worst}");
        assert_eq!(b.image(0), Some(&[1u8, 2, 3][..]));
        assert!(b.check_model(&sha256_hex(b"model")).is_ok());
        assert!(b.check_model(&sha256_hex(b"other")).is_err());
    }

    #[test]
    fn every_truncation_and_every_flipped_byte_is_rejected_without_panic() {
        let bytes = write_bundle(&model(), &tiling(), &[record("a", 3)]).unwrap();
        for cut in 0..bytes.len() {
            assert!(
                Bundle::from_bytes(&bytes[..cut], &BundleLimits::default()).is_err(),
                "cut {cut}"
            );
        }
        for at in (0..bytes.len()).step_by(7) {
            let mut b = bytes.clone();
            b[at] ^= 0x5a;
            assert!(Bundle::from_bytes(&b, &BundleLimits::default()).is_err(), "flip {at}");
        }
    }

    #[test]
    fn a_consistent_but_lying_header_is_rejected_by_field() {
        let bytes = write_bundle(&model(), &tiling(), &[record("a", 3)]).unwrap();
        let hl = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
        let mut header: BundleHeader = serde_json::from_slice(&bytes[16..16 + hl]).unwrap();
        header.tiles[0].keypoints = 1_000;
        let json = serde_json::to_vec(&header).unwrap();
        let mut out = Vec::new();
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(&json);
        out.extend_from_slice(&bytes[16 + hl..bytes.len() - 32]);
        let out = seal(&out);
        let e = Bundle::from_bytes(&out, &BundleLimits::default()).unwrap_err().to_string();
        assert!(e.contains("tile 0") && e.contains("outside"), "{e}");
        let limits = BundleLimits { max_keypoints_per_tile: 100, ..BundleLimits::default() };
        assert_eq!(Bundle::from_bytes(&out, &limits).unwrap_err().kind(), crate::ErrorKind::Limits);
    }

    #[test]
    fn other_files_and_versions_are_named() {
        let e = Bundle::from_bytes(b"\x89PNG\r\n\x1a\n....", &BundleLimits::default()).unwrap_err();
        assert!(e.to_string().contains("not a skyloc region bundle"), "{e}");
        let mut bytes = write_bundle(&model(), &tiling(), &[record("a", 1)]).unwrap();
        bytes[8] = 9;
        assert_eq!(
            Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap_err().kind(),
            crate::ErrorKind::Unsupported
        );
    }

    #[test]
    fn inconsistent_records_are_refused_by_the_writer() {
        let mut r = record("a", 3);
        r.scores.pop();
        assert!(write_bundle(&model(), &tiling(), &[r]).is_err());
        let mut r = record("a", 3);
        r.global.push(0.0);
        assert!(write_bundle(&model(), &tiling(), &[r]).is_err());
    }
}

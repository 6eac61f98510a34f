//! Format version 1: one blob read whole, checked whole by a trailing
//! SHA-256. Kept so that bundles written before version 2 still open
//! ([`super::Bundle::from_bytes`] dispatches here) and can be rewritten as
//! version 2 ([`super::upgrade_v1`]); nothing writes it but [`write()`], for
//! tests of this reader.
//!
//! ## Layout (all integers little-endian)
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic [`MAGIC`] |
//! | 4 | `u32` format version, 1 |
//! | 4 | `u32` header length `H` |
//! | `H` | header, UTF-8 JSON ([`OnDiskHeader`]) |
//! | `P` | payload, `P = header.payload_bytes`; per tile at its offsets: global descriptor `f32 × G`, keypoints `f32 × 2n` (x, y in the tile image's pixels, crate convention), scores `f32 × n`, descriptors `i8 × n·D`, image bytes |
//! | 32 | SHA-256 of every preceding byte |
//!
//! The whole file is read, hashed and decoded at open: what version 2 was
//! made to avoid for large regions.

use super::{
    check_repeated, decode_features, f32s, quantize, BundleLimits, ModelIdentity, TileEntry,
    TileFeatures, TileInput, TilingInfo, FORMAT_NAME, MAGIC,
};
use crate::error::{excerpt, json_reason, Error, Result, ResultExt};
use crate::geo::georef::TileGeoref;
use sha2::{Digest, Sha256};
use std::sync::Arc;

/// This format's version number.
pub const VERSION: u32 = 1;

/// Bytes of the fixed prefix (magic, version, header length).
const PREFIX_BYTES: usize = 16;

/// Bytes of the trailing SHA-256.
const DIGEST_BYTES: usize = 32;

/// One tile's entry in the on-disk JSON header.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OnDiskEntry {
    /// Region the tile belongs to (the source folder's name).
    pub region: String,
    /// The tile's georeference; keypoints are in its `width × height` pixels.
    pub georef: TileGeoref,
    /// See [`TileEntry::network_gsd_m`].
    pub network_gsd_m: f64,
    /// Number of keypoints `n`.
    pub keypoints: usize,
    /// MIME type of the image bytes.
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

/// The on-disk JSON header.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OnDiskHeader {
    /// Always `"skyloc-bundle"`.
    pub format: String,
    /// The model the features were computed with.
    pub model: ModelIdentity,
    /// Names of the regions, in tile order of first appearance.
    pub regions: Vec<String>,
    /// How the tiles were cut.
    pub tiling: TilingInfo,
    /// One entry per tile; tile ids are indices into this list.
    pub tiles: Vec<OnDiskEntry>,
    /// Payload length in bytes.
    pub payload_bytes: u64,
}

/// Serializes tiles as a version-1 bundle (for tests of this reader; the
/// product writes version 2, [`super::write_bundle`]).
///
/// Errors ([`Error::BadInput`]): a tile whose descriptor counts disagree with
/// its keypoints or with `model`'s dimensions, non-finite values, or the same
/// imagery twice.
pub fn write(model: &ModelIdentity, tiling: &TilingInfo, tiles: &[TileInput]) -> Result<Vec<u8>> {
    super::check_no_repeated_tile(
        tiles.iter().map(|t| (&t.georef, t.keypoints.as_slice(), t.descriptors.as_slice())),
    )?;
    let mut payload: Vec<u8> = Vec::new();
    let mut entries = Vec::with_capacity(tiles.len());
    let mut regions: Vec<String> = Vec::new();
    for (id, t) in tiles.iter().enumerate() {
        let what = || format!("bundle tile {id} ({})", t.georef.name);
        super::check_record(t, model, &what())?;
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
        entries.push(OnDiskEntry {
            region: t.region.clone(),
            georef: t.georef.clone(),
            network_gsd_m: t.network_gsd_m,
            keypoints: t.keypoints.len(),
            image_mime: t.image_mime.clone(),
            global_offset,
            keypoints_offset,
            scores_offset,
            descriptors_offset,
            image_offset,
            image_bytes: t.image.len() as u64,
        });
    }
    let header = OnDiskHeader {
        format: FORMAT_NAME.into(),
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
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&header_len.to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&payload);
    Ok(seal(&out))
}

/// `body` (magic, version, header length, header, payload) followed by its
/// SHA-256: a complete version-1 bundle file. Lets tests and the fuzzer build
/// bundles whose structure, not checksum, is wrong.
pub fn seal(body: &[u8]) -> Vec<u8> {
    let mut out = body.to_vec();
    out.extend_from_slice(&Sha256::digest(body));
    out
}

/// A version-1 bundle, decoded whole.
#[derive(Clone, Debug)]
pub(crate) struct Loaded {
    pub header: OnDiskHeader,
    pub entries: Vec<TileEntry>,
    pub globals: Vec<f32>,
    pub features: Vec<Arc<TileFeatures>>,
    pub images: Vec<Vec<u8>>,
}

/// The header and payload of version-1 `bytes`, after the checks of the
/// whole file: size, magic, version, digest, header JSON, payload length,
/// dimensions and tile count against `limits`, sections against the payload.
pub(crate) fn split<'a>(
    bytes: &'a [u8],
    limits: &BundleLimits,
) -> Result<(OnDiskHeader, &'a [u8])> {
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
    if version != VERSION {
        return Err(Error::internal("bundle v1", format!("called for version {version}")));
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
    let header: OnDiskHeader =
        serde_json::from_slice(json).map_err(|e| Error::bad_input("header", json_reason(&e)))?;
    if header.format != FORMAT_NAME {
        return Err(Error::bad_input(
            "header",
            format!("format {} is not \"{FORMAT_NAME}\"", excerpt(&header.format)),
        ));
    }
    let payload = &body[header_end..];
    if payload.len() as u64 != header.payload_bytes {
        return Err(Error::bad_input(
            "payload",
            format!("{} bytes, the header says {}", payload.len(), header.payload_bytes),
        ));
    }
    super::check_dims(&header.model, limits)?;
    if header.tiles.len() as u64 > limits.max_tiles {
        return Err(Error::limit("tiles", limits.max_tiles, header.tiles.len() as u64));
    }
    for (id, e) in header.tiles.iter().enumerate() {
        if e.keypoints as u64 > limits.max_keypoints_per_tile {
            return Err(Error::limit(
                "keypoints",
                limits.max_keypoints_per_tile,
                e.keypoints as u64,
            )
            .context(format!("tile {id} ({})", e.georef.name)));
        }
    }
    let (d, g) = (header.model.descriptor_dim, header.model.global_dim);
    check_sections_fit(&header.tiles, d, g, payload.len())?;
    Ok((header, payload))
}

/// Decodes every tile of a [`split`] bundle and refuses repeated imagery.
pub(crate) fn load(header: OnDiskHeader, payload: &[u8], limits: &BundleLimits) -> Result<Loaded> {
    let (d, g) = (header.model.descriptor_dim, header.model.global_dim);
    let n_tiles = header.tiles.len();
    let mut entries = Vec::with_capacity(n_tiles);
    let mut globals = Vec::with_capacity(n_tiles * g);
    let mut features = Vec::with_capacity(n_tiles);
    let mut images = Vec::with_capacity(n_tiles);
    for (id, e) in header.tiles.iter().enumerate() {
        let what = format!("tile {id} ({})", e.georef.name);
        let (global, f, image) = read_tile(payload, e, d, g, limits).context(&what)?;
        globals.extend_from_slice(&global);
        features.push(Arc::new(f));
        images.push(image.to_vec());
        entries.push(TileEntry {
            region: e.region.clone(),
            georef: e.georef.clone(),
            network_gsd_m: e.network_gsd_m,
            keypoints: e.keypoints,
            image_mime: e.image_mime.clone(),
        });
    }
    check_repeated(
        entries
            .iter()
            .zip(&features)
            .enumerate()
            .map(|(id, (e, f))| (id, &e.georef, f.keypoints.as_slice(), f.descriptors.as_slice())),
    )?;
    Ok(Loaded { header, entries, globals, features, images })
}

/// The raw sections of tile `e` of a [`split`] payload whose tiles [`load`]
/// accepted: global descriptor bytes, the version-2 features block
/// (keypoints, scores, descriptors, as stored) and the image bytes.
pub(crate) fn raw_sections<'a>(
    payload: &'a [u8],
    e: &OnDiskEntry,
    d: usize,
    g: usize,
) -> Result<(&'a [u8], Vec<u8>, &'a [u8])> {
    let n = e.keypoints as u64;
    let global = section(payload, "global descriptor", e.global_offset, g as u64 * 4)?;
    let mut block = Vec::with_capacity((n * (12 + d as u64)) as usize);
    block.extend_from_slice(section(payload, "keypoints", e.keypoints_offset, n * 8)?);
    block.extend_from_slice(section(payload, "scores", e.scores_offset, n * 4)?);
    block.extend_from_slice(section(payload, "descriptors", e.descriptors_offset, n * d as u64)?);
    let image = section(payload, "image", e.image_offset, e.image_bytes)?;
    Ok((global, block, image))
}

/// Refuses tile entries whose sections claim more bytes in all than the
/// payload holds: sections of a written bundle never overlap, and entries
/// that share sections would make a small file expand into gigabytes of
/// decoded tiles.
fn check_sections_fit(entries: &[OnDiskEntry], d: usize, g: usize, payload: usize) -> Result<()> {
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

fn read_tile<'a>(
    payload: &'a [u8],
    e: &OnDiskEntry,
    d: usize,
    g: usize,
    limits: &BundleLimits,
) -> Result<(Vec<f32>, TileFeatures, &'a [u8])> {
    e.georef.validate()?;
    super::check_gsd(e.network_gsd_m)?;
    let n = e.keypoints;
    if n as u64 > limits.max_keypoints_per_tile {
        return Err(Error::limit("keypoints", limits.max_keypoints_per_tile, n as u64));
    }
    let global = f32s(section(payload, "global descriptor", e.global_offset, g as u64 * 4)?);
    let xy = section(payload, "keypoints", e.keypoints_offset, n as u64 * 8)?;
    let scores = section(payload, "scores", e.scores_offset, n as u64 * 4)?;
    let q = section(payload, "descriptors", e.descriptors_offset, (n * d) as u64)?;
    let image = section(payload, "image", e.image_offset, e.image_bytes)?;
    if !global.iter().all(|v| v.is_finite()) {
        return Err(Error::bad_input("features", "a value is not finite"));
    }
    let features = decode_features(xy, scores, q, d)?;
    Ok((global, features, image))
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

fn read_u32(bytes: &[u8], at: usize) -> Result<u32> {
    bytes
        .get(at..at + 4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .ok_or_else(|| Error::bad_input("file", "truncated"))
}

#[cfg(test)]
mod tests {
    use super::super::tests::{model, record, tiling};
    use super::super::Bundle;
    use super::*;

    #[test]
    fn v1_round_trip_keeps_everything_and_quantization_is_small() {
        let recs = vec![record("a", 5), record("b", 0), record("c", 40)];
        let bytes = write(&model(), &tiling(), &recs).unwrap();
        let b = Bundle::from_bytes(&bytes, &BundleLimits::default()).unwrap();
        assert_eq!((b.version(), b.len()), (1, 3));
        assert_eq!(b.regions(), ["r".to_string()]);
        let mut worst = 0.0f32;
        for (id, r) in recs.iter().enumerate() {
            let f = b.features(id).unwrap();
            assert_eq!(b.georef(id), Some(&r.georef));
            assert_eq!(b.global(id), Some(r.global.as_slice()));
            assert_eq!(f.keypoints, r.keypoints);
            assert_eq!(f.scores, r.scores);
            for (a, q) in r.descriptors.chunks_exact(8).zip(f.descriptors.chunks_exact(8)) {
                for (b2, q2) in r.descriptors.chunks_exact(8).zip(f.descriptors.chunks_exact(8)) {
                    let exact: f32 = a.iter().zip(b2).map(|(x, y)| x * y).sum();
                    let quant: f32 = q.iter().zip(q2).map(|(x, y)| x * y).sum();
                    worst = worst.max((exact - quant).abs());
                }
            }
        }
        assert!(worst < 0.02, "dot products moved by {worst}");
        assert_eq!(b.image(0).unwrap(), [1u8, 2, 3]);
        assert!(b.check_model(&super::super::sha256_hex(b"model")).is_ok());
        assert!(b.check_model(&super::super::sha256_hex(b"other")).is_err());
    }

    #[test]
    fn v1_every_truncation_and_every_flipped_byte_is_rejected_without_panic() {
        let bytes = write(&model(), &tiling(), &[record("a", 3)]).unwrap();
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

    /// An unsealed version-1 body: prefix, `header` as JSON, then `payload` parts.
    fn body(header: &OnDiskHeader, payload: &[&[u8]]) -> Vec<u8> {
        let json = serde_json::to_vec(header).unwrap();
        let mut out = Vec::new();
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(&json);
        payload.iter().for_each(|p| out.extend_from_slice(p));
        out
    }

    #[test]
    fn v1_a_consistent_but_lying_header_is_rejected_by_field() {
        let bytes = write(&model(), &tiling(), &[record("a", 3)]).unwrap();
        let hl = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
        let header: OnDiskHeader = serde_json::from_slice(&bytes[16..16 + hl]).unwrap();
        let with = |edit: &dyn Fn(&mut OnDiskEntry)| {
            let mut header = header.clone();
            edit(&mut header.tiles[0]);
            seal(&body(&header, &[&bytes[16 + hl..bytes.len() - 32]]))
        };
        let out = with(&|e| e.image_offset = 1_000);
        let e = Bundle::from_bytes(&out, &BundleLimits::default()).unwrap_err().to_string();
        assert!(e.contains("tile 0") && e.contains("outside"), "{e}");
        let out = with(&|e| e.keypoints = 1_000);
        let e = Bundle::from_bytes(&out, &BundleLimits::default()).unwrap_err().to_string();
        assert!(e.contains("overlap"), "{e}");
        let limits = BundleLimits { max_keypoints_per_tile: 100, ..BundleLimits::default() };
        let e = Bundle::from_bytes(&out, &limits).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Limits);
        assert!(e.to_string().contains("tile 0 (a)"), "{e}");
    }

    #[test]
    fn v1_the_same_imagery_twice_is_refused_at_open() {
        let a = record("a", 4);
        let mut twin = a.clone();
        twin.georef.name = "a-copy".into();
        let bytes = write(&model(), &tiling(), std::slice::from_ref(&a)).unwrap();
        // Write a twin past the writer's own refusal: splice a second entry in.
        let hl = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
        let mut header: OnDiskHeader = serde_json::from_slice(&bytes[16..16 + hl]).unwrap();
        let payload = &bytes[16 + hl..bytes.len() - 32];
        let mut e = header.tiles[0].clone();
        e.georef.name = "a-copy".into();
        let shift = payload.len() as u64;
        for o in [
            &mut e.global_offset,
            &mut e.keypoints_offset,
            &mut e.scores_offset,
            &mut e.descriptors_offset,
            &mut e.image_offset,
        ] {
            *o += shift;
        }
        header.tiles.push(e);
        header.payload_bytes *= 2;
        let out = body(&header, &[payload, payload]);
        let e = Bundle::from_bytes(&seal(&out), &BundleLimits::default()).unwrap_err();
        assert!(e.to_string().contains("same imagery"), "{e}");
        assert!(write(&model(), &tiling(), &[a, twin]).is_err());
    }
}

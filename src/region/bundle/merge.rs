//! Joining bundles built in parts (`skyloc bundle --shard K/N`, then
//! `skyloc bundle --merge`): a region too large for one machine is built by
//! any scheduler as `N` parts, each a valid bundle of its run of tiles, and
//! merged in part order into the bundle one build would have written.

use std::io::{Seek, Write};

use super::v2::{BundleWriter, Encoded};
use super::{Bundle, Store};
use crate::error::{Error, Result, ResultExt};

/// Writes the tiles of `parts`, in order, as one version-2 bundle into
/// `sink`: every tile's features block and image copied as stored (checked
/// on the way), its global descriptor in the parts' coding. Parts built as
/// the shards of one build, merged in shard order, give that build's bytes.
///
/// # Errors
/// [`Error::BadInput`]: no parts, a version-1 part (upgrade it first), parts
/// of different models or tiling records, the same imagery twice, a damaged
/// block (naming its part and tile); the sink's errors.
pub fn merge_into<W: Write + Seek>(parts: &[Bundle], sink: W) -> Result<W> {
    let first = parts.first().ok_or_else(|| Error::bad_input("merge", "no bundle to merge"))?;
    for (i, p) in parts.iter().enumerate() {
        let what = format!("merge: part {}", i + 1);
        if p.model.sha256 != first.model.sha256 {
            return Err(Error::bad_input(what, "it was built with another model than part 1"));
        }
        if p.tiling != first.tiling || p.global_coding != first.global_coding {
            return Err(Error::bad_input(what, "it was cut with other tiling options than part 1"));
        }
    }
    let mut w =
        BundleWriter::new(sink, &first.model, &first.tiling)?.global_coding(first.global_coding);
    for (i, p) in parts.iter().enumerate() {
        copy_tiles(&mut w, p).with_context(|| format!("merge: part {}", i + 1))?;
    }
    w.finish()
}

/// Appends every tile of `part` to `w`, blocks as stored.
fn copy_tiles<W: Write + Seek>(w: &mut BundleWriter<W>, part: &Bundle) -> Result<()> {
    let Store::Blocks(blocks) = &part.store else {
        return Err(Error::bad_input(
            "bundle",
            "it is format version 1: rewrite it with `skyloc bundle --upgrade` first",
        ));
    };
    for (id, e) in part.entries.iter().enumerate() {
        let global = part.global(id).ok_or_else(|| Error::internal("merge", "no global"))?;
        w.add_encoded(Encoded {
            region: &e.region,
            georef: &e.georef,
            network_gsd_m: e.network_gsd_m,
            global: global.to_vec(),
            keypoints: e.keypoints,
            block: blocks.raw_features(id, e)?,
            image: &blocks.image(id, e)?,
            image_mime: &e.image_mime,
        })?;
    }
    Ok(())
}

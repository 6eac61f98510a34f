//! The inlier pairs of the pooled candidates, lifted to the ground, in an
//! order that does not depend on rank ties, with duplicates merged.

use crate::error::{Result, ResultExt};
use crate::geo::georef::TileGeoref;
use crate::geometry::pnp::Correspondence;
use crate::pipeline::rerank::RankedCandidate;

use super::frame::{georef_of, lift_to_ground, GroundFrame};

/// The inlier pairs of the first `count` candidates of `ranked`, lifted to
/// `frame`'s ground plane. `tiles[c.tile]` is the georeference of candidate `c`.
///
/// The pairs come in the order of their tiles' names (then tile ids), not in
/// rank order: the pool, and so the RANSAC's samples, depend on which
/// candidates are pooled and not on how ties among them were ranked.
///
/// Errors: a candidate whose tile id has no georeference ([`Error::BadInput`](crate::Error::BadInput)),
/// or a georeference that cannot be expressed in `frame`.
pub fn pooled_correspondences(
    ranked: &[RankedCandidate],
    tiles: &[TileGeoref],
    frame: &GroundFrame,
    count: usize,
) -> Result<Vec<Correspondence>> {
    lift_pairs(&canonical_order(&ranked[..count.min(ranked.len())], tiles)?, tiles, frame)
}

/// The inlier pairs of `candidates`, in that order, lifted to `frame`'s
/// ground plane.
pub(super) fn lift_pairs(
    candidates: &[&RankedCandidate],
    tiles: &[TileGeoref],
    frame: &GroundFrame,
) -> Result<Vec<Correspondence>> {
    let mut out = Vec::new();
    for c in candidates {
        let tile = georef_of(tiles, c.tile)?;
        for pair in &c.inliers {
            let world_m = lift_to_ground(tile, frame, pair.tile_px)
                .with_context(|| format!("tile {}", tile.name))?;
            out.push(Correspondence { image_px: pair.query_px, world_m });
        }
    }
    Ok(out)
}

/// `candidates` sorted by their tiles' names, then by tile id: an order
/// that does not change when retrieval or the rerank break ties among equal
/// scores differently (as they do when another region's tiles are added to
/// a bundle and shift the global ranks). Before this order the OrthoLoC
/// frame's fix moved between 1.7 and 5.3 m with the other regions of the
/// bundle; with it, and with the PnP spending its whole sample budget
/// ([`crate::geometry::pnp::DEFAULT_MIN_ITERATIONS`]), it is the same pose for every
/// bundle we built.
pub(super) fn canonical_order<'a>(
    candidates: &'a [RankedCandidate],
    tiles: &'a [TileGeoref],
) -> Result<Vec<&'a RankedCandidate>> {
    let mut keyed = candidates
        .iter()
        .map(|c| Ok((georef_of(tiles, c.tile)?.name.as_str(), c.tile, c)))
        .collect::<Result<Vec<_>>>()?;
    keyed.sort_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)));
    Ok(keyed.into_iter().map(|(_, _, c)| c).collect())
}

/// `correspondences` with each group of pairs that share a photo keypoint
/// (bit-identical `image_px`) and whose ground points lie within
/// `radius_m` of the group's first point replaced by one pair at their mean
/// ground point. Pairs of one keypoint further apart stay separate
/// hypotheses for RANSAC. Order: by first occurrence.
pub fn merge_duplicates(correspondences: &[Correspondence], radius_m: f64) -> Vec<Correspondence> {
    let key = |c: &Correspondence| (c.image_px[0].to_bits(), c.image_px[1].to_bits());
    let mut order: Vec<usize> = (0..correspondences.len()).collect();
    order.sort_by_key(|&i| (key(&correspondences[i]), i));
    // (first index, sum of world points, count) per merged observation.
    let mut groups: Vec<(usize, [f64; 3], f64)> = Vec::with_capacity(correspondences.len());
    for run in order.chunk_by(|&a, &b| key(&correspondences[a]) == key(&correspondences[b])) {
        let first_group = groups.len();
        for &i in run {
            let w = correspondences[i].world_m;
            let near = groups[first_group..].iter_mut().find(|(g, _, _)| {
                let a = correspondences[*g].world_m;
                libm::hypot(a[0] - w[0], a[1] - w[1]) <= radius_m && (a[2] - w[2]).abs() <= radius_m
            });
            match near {
                Some((_, sum, n)) => {
                    (0..3).for_each(|d| sum[d] += w[d]);
                    *n += 1.0;
                }
                None => groups.push((i, w, 1.0)),
            }
        }
    }
    groups.sort_by_key(|g| g.0);
    groups
        .into_iter()
        .map(|(i, sum, n)| Correspondence {
            image_px: correspondences[i].image_px,
            world_m: sum.map(|v| v / n),
        })
        .collect()
}

//! Global retrieval: exact nearest reference tiles of a query's global
//! descriptor(s) (paper stage 1, top-50).
//!
//! Exact brute force, not a k-d tree: at the global dimension (256) a k-d
//! tree such as `kiddo` degenerates to a linear scan with overhead, and a
//! region has at most thousands of tiles, so one pass over `T × G` floats
//! (≈ 1 MB for 1000 tiles) is both exact and fastest. With several query
//! views (a rotation search) a tile's distance is its smallest over the views.

use crate::error::{Error, Result};

/// How many tiles the global stage keeps for reranking (paper: 50).
pub const DEFAULT_GLOBAL_TOP_K: usize = 50;

/// One retrieved tile.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Retrieved {
    /// Tile id.
    pub tile: usize,
    /// Euclidean distance between the descriptors (0–2 for unit vectors).
    pub distance: f32,
    /// Index of the query view that gave the distance.
    pub view: usize,
}

/// The `k` tiles nearest to any of `views` (each a global descriptor of
/// `dim` values), by ascending distance, ties to the lower tile id.
/// `tiles` holds `T·dim` values, row-major.
///
/// Errors ([`Error::BadInput`]) for a dimension mismatch or no view.
pub fn top_k(views: &[Vec<f32>], tiles: &[f32], dim: usize, k: usize) -> Result<Vec<Retrieved>> {
    if dim == 0 || !tiles.len().is_multiple_of(dim) || views.iter().any(|v| v.len() != dim) {
        return Err(Error::bad_input("global retrieval", "descriptor dimensions differ"));
    }
    if views.is_empty() {
        return Err(Error::bad_input("global retrieval", "no query descriptor"));
    }
    let mut all: Vec<Retrieved> = tiles
        .chunks_exact(dim)
        .enumerate()
        .map(|(tile, row)| {
            let mut best = Retrieved { tile, distance: f32::INFINITY, view: 0 };
            for (view, q) in views.iter().enumerate() {
                let d2: f32 = q.iter().zip(row).map(|(a, b)| (a - b) * (a - b)).sum();
                let d = d2.sqrt();
                if d < best.distance {
                    best = Retrieved { tile, distance: d, view };
                }
            }
            best
        })
        .collect();
    all.sort_by(|a, b| a.distance.total_cmp(&b.distance).then(a.tile.cmp(&b.tile)));
    all.truncate(k);
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_first_over_the_best_view_with_ties_to_lower_ids() {
        let tiles = vec![1.0, 0.0, 0.0, 1.0, 0.6, 0.8, 0.0, 1.0];
        let r = top_k(&[vec![0.0, 1.0]], &tiles, 2, 3).unwrap();
        assert_eq!(r.iter().map(|x| x.tile).collect::<Vec<_>>(), vec![1, 3, 2]);
        assert_eq!(r[0].distance, 0.0);
        let r = top_k(&[vec![0.0, 1.0], vec![1.0, 0.0]], &tiles, 2, 4).unwrap();
        assert_eq!((r[0].tile, r[1].tile, r[2].tile), (0, 1, 3));
        assert_eq!(r[0].view, 1);
        assert!(top_k(&[vec![1.0]], &tiles, 2, 3).is_err());
        assert!(top_k(&[], &tiles, 2, 3).is_err());
    }
}

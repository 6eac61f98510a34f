//! Global retrieval: exact nearest reference tiles of a query's global
//! descriptor(s) (paper stage 1, top-50).
//!
//! Exact brute force, not a k-d tree: at the global dimension (256) a k-d
//! tree such as `kiddo` degenerates to a linear scan with overhead, so one
//! pass over `T × G` floats is both exact and fastest (10⁵ tiles: 100 MB of
//! `f32`, read once per photo). With several query views (a rotation search)
//! a tile's distance is its smallest over the views.
//!
//! The squared distance is summed in [`LANES`] independent partial sums,
//! combined in a fixed order: the compiler turns that into SIMD (AVX, NEON,
//! WebAssembly `simd128`), and since the order of the additions is written
//! down (Rust never reassociates or contracts floating point), every target
//! computes the same bits. The `k` nearest are selected in linear time and
//! only they are sorted.

use crate::error::{Error, Result};

/// Independent partial sums of a squared distance (8 `f32`: one AVX
/// register, two `simd128` ones).
pub const LANES: usize = 8;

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
    // Ranked by squared distance (same order as the distance), rooted for the k kept.
    let mut all: Vec<Retrieved> = tiles
        .chunks_exact(dim)
        .enumerate()
        .map(|(tile, row)| {
            let mut best = Retrieved { tile, distance: f32::INFINITY, view: 0 };
            for (view, q) in views.iter().enumerate() {
                let d2 = squared_distance(q, row);
                if d2 < best.distance {
                    best = Retrieved { tile, distance: d2, view };
                }
            }
            best
        })
        .collect();
    let order =
        |a: &Retrieved, b: &Retrieved| a.distance.total_cmp(&b.distance).then(a.tile.cmp(&b.tile));
    if k < all.len() {
        if k == 0 {
            return Ok(Vec::new());
        }
        all.select_nth_unstable_by(k - 1, order);
        all.truncate(k);
    }
    all.sort_by(order);
    for r in &mut all {
        r.distance = r.distance.sqrt();
    }
    Ok(all)
}

/// `Σ (a − b)²` over equal-length `a` and `b`, in [`LANES`] partial sums
/// (lane `i` takes elements `i, i + LANES, …`; a tail shorter than a lane
/// group goes to the first lanes), combined pairwise: `((s0 + s1) + (s2 +
/// s3)) + ((s4 + s5) + (s6 + s7))`.
pub fn squared_distance(a: &[f32], b: &[f32]) -> f32 {
    let mut s = [0.0f32; LANES];
    let mut ca = a.chunks_exact(LANES);
    let mut cb = b.chunks_exact(LANES);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for i in 0..LANES {
            let d = x[i] - y[i];
            s[i] += d * d;
        }
    }
    for (i, (x, y)) in ca.remainder().iter().zip(cb.remainder()).enumerate() {
        let d = x - y;
        s[i] += d * d;
    }
    ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]))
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
        assert!(top_k(&[vec![0.0, 1.0]], &tiles, 2, 0).unwrap().is_empty());
    }

    #[test]
    fn selection_agrees_with_a_full_sort_on_many_tiles_with_ties() {
        // 2 000 tiles of dimension 19 (not a multiple of the lanes), many exact ties.
        let dim = 19;
        let mut rng = crate::rng::SplitMix64::new(7);
        let tiles: Vec<f32> = (0..2000 * dim).map(|_| (rng.next_u64() % 5) as f32 / 4.0).collect();
        let views: Vec<Vec<f32>> =
            (0..3).map(|v| (0..dim).map(|i| ((i + v) % 3) as f32 / 2.0).collect()).collect();
        let got = top_k(&views, &tiles, dim, 50).unwrap();
        let mut want: Vec<(f32, usize)> = tiles
            .chunks_exact(dim)
            .enumerate()
            .map(|(t, row)| {
                let d =
                    views.iter().map(|q| squared_distance(q, row)).fold(f32::INFINITY, f32::min);
                (d, t)
            })
            .collect();
        want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let got_ids: Vec<usize> = got.iter().map(|r| r.tile).collect();
        let want_ids: Vec<usize> = want.iter().take(50).map(|w| w.1).collect();
        assert_eq!(got_ids, want_ids);
        for (g, w) in got.iter().zip(&want) {
            assert_eq!(g.distance, w.0.sqrt());
        }
    }

    #[test]
    fn the_lane_sum_is_the_written_order_of_additions() {
        let a: Vec<f32> = (0..11).map(|i| i as f32 * 0.1).collect();
        let b = vec![0.0f32; 11];
        let sq = |i: usize| a[i] * a[i];
        let lanes: Vec<f32> =
            (0..LANES).map(|l| sq(l) + if l + LANES < 11 { sq(l + LANES) } else { 0.0 }).collect();
        // Lanes 0–2 hold two terms (elements l and l + 8), the rest one; combined pairwise.
        let want = ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]))
            + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]));
        assert_eq!(squared_distance(&a, &b), want);
    }
}

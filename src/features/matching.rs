//! Exact nearest neighbours of L2-normalized descriptors (spec §5.1, §9 row 13).
//!
//! The reference code uses approximate FLANN k = 2 searches in both
//! directions; skyloc computes the same statistics exactly, by brute force
//! over the matrix of dot products, streamed in blocks of reference rows so
//! the matrix is never stored. For unit vectors the Euclidean distance is
//! `d = sqrt(max(0, 2 − 2·dot))`, so the nearest neighbour is the row with
//! the largest dot product.
//!
//! Determinism: every dot product is accumulated in one fixed order (eight
//! interleaved partial sums, reduced pairwise, then the tail), whatever the
//! blocking, so results are bit-identical across platforms and block sizes.
//! Ties go to the lowest index.

use crate::error::{Error, Result};

/// Number of independent partial sums per dot product. Eight `f32` lanes fill
/// two 128-bit registers (SSE2, wasm simd128) or one 256-bit register.
const LANES: usize = 8;

/// Bytes of reference descriptors processed per block, so that a block stays
/// in the L2 cache while every query row streams past it.
pub const REFERENCE_BLOCK_BYTES: usize = 128 * 1024;

/// A borrowed set of descriptors: `len()` rows of `dim()` `f32`s, row-major.
///
/// The producer L2-normalizes the rows; distances computed by
/// [`nearest_neighbours`] assume unit rows (they are `sqrt(max(0, 2 − 2·dot))`).
#[derive(Clone, Copy, Debug)]
pub struct DescriptorSet<'a> {
    data: &'a [f32],
    dim: usize,
}

impl<'a> DescriptorSet<'a> {
    /// Wraps `data` as rows of `dim` values.
    ///
    /// Errors ([`Error::BadInput`]): `dim == 0`, `data.len()` not a multiple of
    /// `dim`, or a value that is not finite. An empty `data` is an empty set.
    pub fn new(data: &'a [f32], dim: usize) -> Result<Self> {
        if dim == 0 {
            return Err(Error::bad_input("descriptors", "dimension is 0"));
        }
        if !data.len().is_multiple_of(dim) {
            return Err(Error::bad_input(
                "descriptors",
                format!("{} values are not a whole number of rows of {dim}", data.len()),
            ));
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(Error::bad_input(
                "descriptors",
                format!("value {} of row {} is not finite", i % dim, i / dim),
            ));
        }
        Ok(Self { data, dim })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Values per row.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Row `i`; an empty slice when `i >= len()`.
    pub fn row(&self, i: usize) -> &'a [f32] {
        let start = i.saturating_mul(self.dim);
        self.data.get(start..start.saturating_add(self.dim)).unwrap_or(&[])
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &'a [f32] {
        self.data
    }
}

/// The nearest-neighbour statistics of one query row.
///
/// Distances are Euclidean between unit vectors, in `[0, 2]`; a missing
/// neighbour (a set with a single row) has distance `+∞`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct NnMatch {
    /// Query row index.
    pub query: usize,
    /// Index of the query's nearest reference row (lowest index on ties).
    pub reference: usize,
    /// Distance from the query to its nearest reference row.
    pub distance: f32,
    /// Distance from the query to its second-nearest reference row.
    pub second_distance: f32,
    /// Distance from the reference row to *its* nearest query row.
    pub reverse_distance: f32,
    /// Distance from the reference row to its second-nearest query row.
    pub reverse_second_distance: f32,
    /// True when the reference row's nearest query row is `query`.
    pub mutual: bool,
}

/// The two largest dot products seen so far and the index of the largest.
#[derive(Clone, Copy, Debug)]
struct Top2 {
    best: f32,
    second: f32,
    index: usize,
}

impl Top2 {
    const EMPTY: Top2 = Top2 { best: f32::NEG_INFINITY, second: f32::NEG_INFINITY, index: 0 };

    /// Offers `dot` of row `index`; rows must be offered in ascending index
    /// order, so a strict comparison keeps the lowest index on ties.
    #[inline(always)]
    fn offer(&mut self, dot: f32, index: usize) {
        if dot > self.best {
            self.second = self.best;
            self.best = dot;
            self.index = index;
        } else if dot > self.second {
            self.second = dot;
        }
    }
}

/// Euclidean distance of unit vectors with dot product `dot`.
#[inline]
fn unit_distance(dot: f32) -> f32 {
    let d2 = 2.0 - 2.0 * dot;
    if d2 > 0.0 {
        d2.sqrt()
    } else {
        0.0
    }
}

#[inline(always)]
fn reduce(acc: &[f32; LANES]) -> f32 {
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// The `c`-th chunk of [`LANES`] values of `v` (callers keep `c` below `v.len() / LANES`).
#[inline(always)]
fn lane_chunk(v: &[f32], c: usize) -> &[f32; LANES] {
    let o = c * LANES;
    match v.get(o..o + LANES).and_then(|s| <&[f32; LANES]>::try_from(s).ok()) {
        Some(chunk) => chunk,
        None => &[0.0; LANES],
    }
}

/// Dot product with the crate's fixed accumulation order.
///
/// Written over fixed-size `[f32; LANES]` chunks: LLVM vectorizes that form
/// (2.8× faster than zipped `chunks_exact` iterators, measured 15 vs 43 ms
/// per 1024 × 512 × 128 pair) with the same operations in the same order.
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len()) / LANES;
    let mut acc = [0.0f32; LANES];
    for c in 0..n {
        let (x, y) = (lane_chunk(a, c), lane_chunk(b, c));
        for k in 0..LANES {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0f32;
    for (x, y) in a.iter().zip(b).skip(n * LANES) {
        tail += x * y;
    }
    reduce(&acc) + tail
}

/// Four dot products of `q` with `r0..r3`, each bit-identical to [`dot`],
/// sharing the loads of `q`: the SIMD kernel where one is compiled in
/// ([`simd::dot4`]), else [`dot4_portable`].
#[inline(always)]
fn dot4(q: &[f32], r0: &[f32], r1: &[f32], r2: &[f32], r3: &[f32]) -> [f32; 4] {
    #[cfg(any(
        all(target_arch = "x86_64", target_feature = "sse2"),
        all(target_arch = "wasm32", target_feature = "simd128")
    ))]
    if let Some(d) = simd::dot4(q, r0, r1, r2, r3) {
        return d;
    }
    dot4_portable(q, r0, r1, r2, r3)
}

/// [`dot4`] in portable code: the reference the SIMD kernels must equal bit for bit.
#[inline(always)]
fn dot4_portable(q: &[f32], r0: &[f32], r1: &[f32], r2: &[f32], r3: &[f32]) -> [f32; 4] {
    let n = q.len() / LANES;
    let mut a = [[0.0f32; LANES]; 4];
    for c in 0..n {
        let x = lane_chunk(q, c);
        let (y0, y1, y2, y3) =
            (lane_chunk(r0, c), lane_chunk(r1, c), lane_chunk(r2, c), lane_chunk(r3, c));
        for k in 0..LANES {
            a[0][k] += x[k] * y0[k];
            a[1][k] += x[k] * y1[k];
            a[2][k] += x[k] * y2[k];
            a[3][k] += x[k] * y3[k];
        }
    }
    let tail = |t: &[f32]| {
        let mut s = 0.0f32;
        for (x, y) in q.iter().zip(t).skip(n * LANES) {
            s += x * y;
        }
        s
    };
    [
        reduce(&a[0]) + tail(r0),
        reduce(&a[1]) + tail(r1),
        reduce(&a[2]) + tail(r2),
        reduce(&a[3]) + tail(r3),
    ]
}

/// Explicit 128-bit SIMD for [`dot4`] (x86_64 SSE2, part of its baseline;
/// wasm32 with `+simd128`, as the web build is compiled).
///
/// Why not leave it to the autovectorizer: the portable form's speed depends
/// on how LLVM allocates registers around the branchy top-2 bookkeeping of
/// [`nearest_neighbours`]; measured on this project's 2-core x86_64 machine,
/// the same portable loop took 4.7 or 19.9 ms per 1024 × 512 × 128 pair
/// depending on the surrounding code, and this kernel 4.7–5.0 ms in every
/// context. It performs the portable form's operations in its order — lanes
/// 0–3 and 4–7 in two registers, multiply then add (no FMA), the pairwise
/// reduction, `+ 0.0` for the empty tail — so results are bit-identical
/// (tested against [`dot4_portable`]).
#[cfg(any(
    all(target_arch = "x86_64", target_feature = "sse2"),
    all(target_arch = "wasm32", target_feature = "simd128")
))]
mod simd {
    use super::LANES;

    #[cfg(target_arch = "wasm32")]
    use core::arch::wasm32 as arch;
    #[cfg(target_arch = "x86_64")]
    use core::arch::x86_64 as arch;

    #[cfg(target_arch = "x86_64")]
    type F32x4 = arch::__m128;
    #[cfg(target_arch = "wasm32")]
    type F32x4 = arch::v128;

    /// 4 floats from `p`. Safety: `p..p + 4` must be readable `f32`s.
    #[inline(always)]
    unsafe fn load(p: *const f32) -> F32x4 {
        #[cfg(target_arch = "x86_64")]
        return arch::_mm_loadu_ps(p);
        #[cfg(target_arch = "wasm32")]
        return arch::v128_load(p.cast::<arch::v128>());
    }

    /// `acc + x·y`, lane-wise, multiply then add.
    #[inline(always)]
    unsafe fn mul_add(acc: F32x4, x: F32x4, y: F32x4) -> F32x4 {
        #[cfg(target_arch = "x86_64")]
        return arch::_mm_add_ps(acc, arch::_mm_mul_ps(x, y));
        #[cfg(target_arch = "wasm32")]
        return arch::f32x4_add(acc, arch::f32x4_mul(x, y));
    }

    /// `((a0 + a4) + (a1 + a5)) + ((a2 + a6) + (a3 + a7))` for `lo = a0..a3`, `hi = a4..a7`.
    #[inline(always)]
    unsafe fn reduce(lo: F32x4, hi: F32x4) -> f32 {
        let mut v = [0.0f32; 4];
        #[cfg(target_arch = "x86_64")]
        arch::_mm_storeu_ps(v.as_mut_ptr(), arch::_mm_add_ps(lo, hi));
        #[cfg(target_arch = "wasm32")]
        arch::v128_store(v.as_mut_ptr().cast::<arch::v128>(), arch::f32x4_add(lo, hi));
        (v[0] + v[1]) + (v[2] + v[3])
    }

    #[inline(always)]
    unsafe fn zero() -> F32x4 {
        #[cfg(target_arch = "x86_64")]
        return arch::_mm_setzero_ps();
        #[cfg(target_arch = "wasm32")]
        return arch::f32x4_splat(0.0);
    }

    /// [`super::dot4`] when every row has `q.len()` values, a multiple of
    /// [`LANES`]; `None` otherwise (the caller falls back to portable code).
    #[inline(always)]
    pub(super) fn dot4(
        q: &[f32],
        r0: &[f32],
        r1: &[f32],
        r2: &[f32],
        r3: &[f32],
    ) -> Option<[f32; 4]> {
        let len = q.len();
        if !len.is_multiple_of(LANES) || [r0, r1, r2, r3].iter().any(|r| r.len() != len) {
            return None;
        }
        let rows = [r0.as_ptr(), r1.as_ptr(), r2.as_ptr(), r3.as_ptr()];
        // SAFETY: the target feature is enabled at compile time (cfg above),
        // and every load reads 4 f32 at offset o or o + 4 with o + 8 <= len,
        // inside `q` and each `r`, whose lengths were checked to equal `len`.
        unsafe {
            let mut lo = [zero(); 4];
            let mut hi = [zero(); 4];
            let pq = q.as_ptr();
            for o in (0..len).step_by(LANES) {
                let (xl, xh) = (load(pq.add(o)), load(pq.add(o + 4)));
                for k in 0..4 {
                    lo[k] = mul_add(lo[k], xl, load(rows[k].add(o)));
                    hi[k] = mul_add(hi[k], xh, load(rows[k].add(o + 4)));
                }
            }
            Some(std::array::from_fn(|k| reduce(lo[k], hi[k]) + 0.0))
        }
    }
}

/// For every query row, its nearest and second-nearest reference rows, and
/// the reference row's own nearest and second-nearest query rows (the
/// "reverse" search), computed exactly.
///
/// Returns one [`NnMatch`] per query row, in query order; an empty vector
/// when either set is empty. Errors: [`Error::BadInput`] when the dimensions differ.
///
/// Cost: `len(query) · len(reference) · dim` multiply-adds; memory: two
/// small per-row arrays (the dot-product matrix is never stored).
pub fn nearest_neighbours(
    query: &DescriptorSet,
    reference: &DescriptorSet,
) -> Result<Vec<NnMatch>> {
    let dim = query.dim();
    if dim != reference.dim() {
        return Err(Error::bad_input(
            "nearest neighbours",
            format!(
                "query descriptors have {dim} values, reference descriptors {}",
                reference.dim()
            ),
        ));
    }
    let (nq, nr) = (query.len(), reference.len());
    if nq == 0 || nr == 0 {
        return Ok(Vec::new());
    }
    let mut forward = vec![Top2::EMPTY; nq];
    let mut reverse = vec![Top2::EMPTY; nr];
    let block_rows =
        (REFERENCE_BLOCK_BYTES / dim.saturating_mul(std::mem::size_of::<f32>())).max(4) / 4 * 4;

    for (block_index, block) in reference.as_slice().chunks(block_rows * dim).enumerate() {
        let first = block_index * block_rows;
        let rev = match reverse.get_mut(first..first + block.len() / dim) {
            Some(r) => r,
            None => return Err(Error::internal("nearest neighbours", "block out of range")),
        };
        for ((qi, q), fwd) in query.as_slice().chunks_exact(dim).enumerate().zip(forward.iter_mut())
        {
            let quads = block.chunks_exact(4 * dim);
            let rest = quads.remainder();
            let mut j = 0usize;
            for (quad, rev4) in quads.zip(rev.chunks_exact_mut(4)) {
                let (r0, tail) = quad.split_at(dim);
                let (r1, tail) = tail.split_at(dim);
                let (r2, r3) = tail.split_at(dim);
                let d = dot4(q, r0, r1, r2, r3);
                for (k, (&dk, rv)) in d.iter().zip(rev4.iter_mut()).enumerate() {
                    fwd.offer(dk, first + j + k);
                    rv.offer(dk, qi);
                }
                j += 4;
            }
            for (r, rv) in rest.chunks_exact(dim).zip(rev.iter_mut().skip(j)) {
                let dk = dot(q, r);
                fwd.offer(dk, first + j);
                rv.offer(dk, qi);
                j += 1;
            }
        }
    }

    let mut out = Vec::with_capacity(nq);
    for (qi, f) in forward.iter().enumerate() {
        let r = reverse.get(f.index).copied().unwrap_or(Top2::EMPTY);
        out.push(NnMatch {
            query: qi,
            reference: f.index,
            distance: unit_distance(f.best),
            second_distance: unit_distance(f.second),
            reverse_distance: unit_distance(r.best),
            reverse_second_distance: unit_distance(r.second),
            mutual: r.index == qi,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn random_unit_rows(seed: u64, n: usize, dim: usize) -> Vec<f32> {
        let mut r = SplitMix64::new(seed);
        let mut v: Vec<f32> = (0..n * dim).map(|_| (r.next_f64() * 2.0 - 1.0) as f32).collect();
        for row in v.chunks_exact_mut(dim) {
            let norm = row.iter().map(|x| x * x).sum::<f32>().sqrt();
            row.iter_mut().for_each(|x| *x /= norm);
        }
        v
    }

    /// The whole similarity matrix, then plain argmax scans.
    fn naive(q: &DescriptorSet, r: &DescriptorSet) -> Vec<NnMatch> {
        let (nq, nr) = (q.len(), r.len());
        let s: Vec<Vec<f32>> =
            (0..nq).map(|i| (0..nr).map(|j| dot(q.row(i), r.row(j))).collect()).collect();
        let top2 = |vals: &mut dyn Iterator<Item = f32>| {
            let vals: Vec<f32> = vals.collect();
            let mut best = 0;
            for (i, &v) in vals.iter().enumerate() {
                if v > vals[best] {
                    best = i;
                }
            }
            let second = vals
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != best)
                .map(|(_, &v)| v)
                .fold(f32::NEG_INFINITY, f32::max);
            (best, vals[best], second)
        };
        (0..nq)
            .map(|i| {
                let (j, b, s2) = top2(&mut s[i].iter().copied());
                let (k, rb, rs2) = top2(&mut (0..nq).map(|ii| s[ii][j]));
                NnMatch {
                    query: i,
                    reference: j,
                    distance: unit_distance(b),
                    second_distance: unit_distance(s2),
                    reverse_distance: unit_distance(rb),
                    reverse_second_distance: unit_distance(rs2),
                    mutual: k == i,
                }
            })
            .collect()
    }

    #[test]
    fn equals_naive_on_random_data() {
        for (seed, nq, nr, dim) in [
            (1, 37, 53, 16),
            (2, 100, 300, 128),
            (3, 5, 2000, 13),
            (4, 64, 1, 8),
            (5, 1, 9, 3),
            (6, 20, 203, 512),
        ] {
            let qd = random_unit_rows(seed, nq, dim);
            let rd = random_unit_rows(seed + 100, nr, dim);
            let q = DescriptorSet::new(&qd, dim).unwrap();
            let r = DescriptorSet::new(&rd, dim).unwrap();
            let fast = nearest_neighbours(&q, &r).unwrap();
            assert_eq!(fast, naive(&q, &r), "seed {seed}");
            // Against f64 distances.
            for m in &fast {
                let d64 = q
                    .row(m.query)
                    .iter()
                    .zip(r.row(m.reference))
                    .map(|(a, b)| ((a - b) as f64).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!((d64 - m.distance as f64).abs() < 1e-3, "{d64} vs {}", m.distance);
            }
        }
    }

    #[test]
    fn dot4_is_bit_identical_to_dot() {
        let v = random_unit_rows(9, 5, 21);
        let rows: Vec<&[f32]> = v.chunks_exact(21).collect();
        let d = dot4(rows[0], rows[1], rows[2], rows[3], rows[4]);
        for k in 0..4 {
            assert_eq!(d[k].to_bits(), dot(rows[0], rows[k + 1]).to_bits());
        }
    }

    #[test]
    fn identical_sets_match_themselves_mutually() {
        let d = random_unit_rows(11, 50, 32);
        let s = DescriptorSet::new(&d, 32).unwrap();
        for m in nearest_neighbours(&s, &s).unwrap() {
            assert_eq!(m.reference, m.query);
            assert!(m.mutual);
            assert!(m.distance < 1e-3);
            assert!(m.second_distance > m.distance);
        }
    }

    #[test]
    fn ties_go_to_the_lowest_index_and_single_rows_have_no_second() {
        let q = [1.0f32, 0.0];
        let r = [0.0f32, 1.0, 1.0, 0.0, 1.0, 0.0];
        let (qs, rs) = (DescriptorSet::new(&q, 2).unwrap(), DescriptorSet::new(&r, 2).unwrap());
        let m = nearest_neighbours(&qs, &rs).unwrap();
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].reference, 1);
        assert_eq!(m[0].distance, 0.0);
        assert_eq!(m[0].second_distance, 0.0);
        assert_eq!(m[0].reverse_second_distance, f32::INFINITY);
        assert!(m[0].mutual);
        let one = DescriptorSet::new(&r[2..4], 2).unwrap();
        assert_eq!(nearest_neighbours(&qs, &one).unwrap()[0].second_distance, f32::INFINITY);
    }

    #[test]
    fn bad_and_empty_inputs() {
        assert!(DescriptorSet::new(&[1.0, 2.0, 3.0], 2).is_err());
        assert!(DescriptorSet::new(&[1.0], 0).is_err());
        assert!(DescriptorSet::new(&[1.0, f32::NAN], 2).is_err());
        let e = DescriptorSet::new(&[], 4).unwrap();
        assert!(e.is_empty());
        assert_eq!(e.row(0), &[] as &[f32]);
        let a = DescriptorSet::new(&[1.0, 0.0, 0.0, 0.0], 4).unwrap();
        assert_eq!(nearest_neighbours(&a, &e).unwrap(), vec![]);
        assert_eq!(nearest_neighbours(&e, &a).unwrap(), vec![]);
        let b = DescriptorSet::new(&[1.0, 0.0], 2).unwrap();
        assert!(matches!(nearest_neighbours(&a, &b), Err(Error::BadInput { .. })));
    }

    #[test]
    fn the_simd_kernel_equals_the_portable_one_bit_for_bit() {
        for dim in [8usize, 64, 128, 136] {
            let rows = random_unit_rows(21, 5, dim);
            let row = |i: usize| &rows[i * dim..(i + 1) * dim];
            let got = dot4(row(0), row(1), row(2), row(3), row(4));
            let want = dot4_portable(row(0), row(1), row(2), row(3), row(4));
            assert_eq!(got.map(f32::to_bits), want.map(f32::to_bits), "dim {dim}");
            for (k, g) in got.iter().enumerate() {
                assert_eq!(g.to_bits(), dot(row(0), row(k + 1)).to_bits(), "dim {dim} row {k}");
            }
        }
        // Rows of unequal length (never produced by DescriptorSet) take the portable path.
        let a = random_unit_rows(22, 1, 16);
        let short = &a[..8];
        assert_eq!(dot4(&a, short, &a, &a, &a), dot4_portable(&a, short, &a, &a, &a));
    }
}

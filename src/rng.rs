//! A small seeded random number generator, identical on every platform.
//!
//! RANSAC must give the same answer natively and in WebAssembly for the same
//! seed, so it draws from this fixed algorithm (SplitMix64, Steele et al. 2014)
//! rather than from a crate whose stream may change between versions or pull in
//! an OS entropy source on `wasm32`. It is not cryptographic.

/// SplitMix64: 64-bit state, one add-and-mix per draw.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose stream is fully determined by `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 uniformly distributed bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform `f64` in `[0, 1)` (53 random bits).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A uniform integer in `[0, n)`, without modulo bias. Returns 0 for `n == 0`.
    pub fn below(&mut self, n: usize) -> usize {
        if n <= 1 {
            return 0;
        }
        let n = n as u64;
        // Lemire's widening multiply with rejection of the biased low zone.
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = (self.next_u64() as u128) * (n as u128);
            if (m as u64) >= threshold {
                return (m >> 64) as usize;
            }
        }
    }

    /// Fills `out` with distinct indices drawn uniformly from `[0, n)`.
    ///
    /// Returns `false` (leaving `out` unspecified) when `out.len() > n`.
    /// Meant for the small `k` of minimal samples: O(k²) comparisons.
    pub fn distinct_indices(&mut self, n: usize, out: &mut [usize]) -> bool {
        if out.len() > n {
            return false;
        }
        for i in 0..out.len() {
            loop {
                let c = self.below(n);
                if !out[..i].contains(&c) {
                    out[i] = c;
                    break;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_stream_for_seed_zero() {
        // Reference values of SplitMix64 with state 0 (Vigna's splitmix64.c).
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(r.next_u64(), 0x06C4_5D18_8009_454F);
    }

    #[test]
    fn below_is_in_range_and_roughly_uniform() {
        let mut r = SplitMix64::new(7);
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[r.below(5)] += 1;
        }
        for c in counts {
            assert!((9_000..11_000).contains(&c), "{counts:?}");
        }
        assert_eq!(r.below(0), 0);
        assert_eq!(r.below(1), 0);
    }

    #[test]
    fn distinct_indices_are_distinct() {
        let mut r = SplitMix64::new(1);
        let mut out = [0usize; 4];
        for _ in 0..1000 {
            assert!(r.distinct_indices(6, &mut out));
            for i in 0..4 {
                assert!(out[i] < 6);
                for j in 0..i {
                    assert_ne!(out[i], out[j]);
                }
            }
        }
        assert!(!r.distinct_indices(3, &mut out));
    }
}

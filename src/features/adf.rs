//! The adaptive distance filter (ADF) of CurriculumLoc (spec §5.2, §9 row 12).
//!
//! For forward match `j` (a query row and its nearest reference row) with
//! nearest distance `d_j` and second-nearest distance `d'_j`, the *gap* is
//! `g_j = d'_j − d_j ≥ 0`; a large gap means an unambiguous match. The
//! threshold `τ` adapts to the image pair. Three modes:
//!
//! * [`AdfMode::Paper`]: `τ` = the true mean gap ([`mean_gap`]); keep
//!   `j` iff it is a **mutual** nearest neighbour and its **forward** gap
//!   `g_j > τ` (strict). The reverse gap is *not* tested: the paper's formula
//!   is one-sided, and the mutual check is the released code's intent that
//!   the spec's recommendation adds (§9 row 12).
//! * [`AdfMode::Legacy`] (default): the released code. `τ` comes from its running
//!   formula with the division inside the loop ([`legacy_tau`], ≈ `g_N / N`,
//!   essentially 0); keep `j` iff forward gap `> τ`, the reference row's own
//!   (reverse) gap `> τ`, and the match is mutual.
//! * [`AdfMode::Off`]: mutual nearest neighbours only.
//!
//! **Why the default is the released code's filter, not the paper's
//! formula** (the spec recommends the paper's, §9 row 12; the paper's own
//! numbers were most likely made with the released one). Cross-domain
//! descriptor gaps are small and alike for right and wrong matches, so the
//! mean-gap test removes about half of the right ones before RANSAC can
//! sort them; RANSAC and the pose's tile confirmation
//! ([`crate::pipeline::localize::MIN_CONFIRMING_TILES`]) are the better filter.
//! Measured with the inlier-count score on all three real regions: Brighton
//! photos keep 40–80 % more PnP inliers and 8 of 12 are confirmed (paper
//! formula: 7), the OrthoLoC frame has 76 inliers instead of 51.
//!
//! Gaps are computed in `f64` from the `f32` distances. A match whose
//! second-nearest neighbour does not exist (a one-row set) has gap `+∞`:
//! it passes every gap test and is left out of `τ`'s average.

use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::features::matching::NnMatch;

/// Which adaptive distance filter to apply (see the module docs).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum AdfMode {
    /// Paper formula (true mean gap, strict forward test) plus mutual NN.
    Paper,
    /// The released code: running-formula τ ≈ 0, forward and reverse gap
    /// tests, mutual NN (the default, see the module docs).
    #[default]
    Legacy,
    /// Mutual nearest neighbours only.
    Off,
}

impl AdfMode {
    /// Every mode.
    pub const ALL: [AdfMode; 3] = [AdfMode::Paper, AdfMode::Legacy, AdfMode::Off];

    /// The lowercase name used by serde, [`FromStr`] and [`fmt::Display`].
    pub fn name(self) -> &'static str {
        match self {
            AdfMode::Paper => "paper",
            AdfMode::Legacy => "legacy",
            AdfMode::Off => "off",
        }
    }
}

impl fmt::Display for AdfMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for AdfMode {
    type Err = Error;

    /// Parses `paper`, `legacy` or `off` (ASCII case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        AdfMode::ALL.into_iter().find(|m| m.name().eq_ignore_ascii_case(s.trim())).ok_or_else(
            || Error::bad_input("ADF mode", format!("{s:?} is not one of paper, legacy, off")),
        )
    }
}

/// Forward gap `g = d' − d` (second-nearest minus nearest distance), `f64`.
pub fn forward_gap(m: &NnMatch) -> f64 {
    m.second_distance as f64 - m.distance as f64
}

/// Reverse gap of the matched reference row: its second-nearest minus
/// nearest distance among the query rows, `f64`.
pub fn reverse_gap(m: &NnMatch) -> f64 {
    m.reverse_second_distance as f64 - m.reverse_distance as f64
}

/// The paper's `τ`: the arithmetic mean of the finite forward gaps of
/// `matches` (distance units). 0 when no gap is finite.
pub fn mean_gap(matches: &[NnMatch]) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for g in matches.iter().map(forward_gap).filter(|g| g.is_finite()) {
        sum += g;
        n += 1;
    }
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// The released code's `τ`: `τ₀ = 0`, `τ_j = (τ_{j−1} + g_j) / N` over the
/// finite forward gaps in the order given (query order), `N` their count.
/// This equals `Σ_j g_j / N^(N−j+1)` ≈ `g_N / N` (spec §5.2). 0 when no gap
/// is finite.
pub fn legacy_tau(matches: &[NnMatch]) -> f64 {
    let n = matches.iter().filter(|m| forward_gap(m).is_finite()).count();
    let mut tau = 0.0f64;
    for g in matches.iter().map(forward_gap).filter(|g| g.is_finite()) {
        tau = (tau + g) / n as f64;
    }
    tau
}

/// The matches of `matches` (in their given order) that pass the filter of
/// `mode`; see the module docs. `matches` are the forward matches of one
/// image pair, as returned by [`crate::features::matching::nearest_neighbours`].
pub fn adaptive_distance_filter(matches: &[NnMatch], mode: AdfMode) -> Vec<NnMatch> {
    match mode {
        AdfMode::Paper => {
            let tau = mean_gap(matches);
            matches.iter().filter(|m| m.mutual && forward_gap(m) > tau).copied().collect()
        }
        AdfMode::Legacy => {
            let tau = legacy_tau(matches);
            matches
                .iter()
                .filter(|m| m.mutual && forward_gap(m) > tau && reverse_gap(m) > tau)
                .copied()
                .collect()
        }
        AdfMode::Off => matches.iter().filter(|m| m.mutual).copied().collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(query: usize, d: f32, d2: f32, rd: f32, rd2: f32, mutual: bool) -> NnMatch {
        NnMatch {
            query,
            reference: query,
            distance: d,
            second_distance: d2,
            reverse_distance: rd,
            reverse_second_distance: rd2,
            mutual,
        }
    }

    /// Gaps 0.5, 0.25, 0.125, 0.0 (exact in binary), all mutual, reverse gaps equal.
    fn four() -> Vec<NnMatch> {
        vec![
            m(0, 0.25, 0.75, 0.25, 0.75, true),
            m(1, 0.5, 0.75, 0.5, 0.75, true),
            m(2, 0.5, 0.625, 0.5, 0.625, true),
            m(3, 0.5, 0.5, 0.5, 0.5, true),
        ]
    }

    #[test]
    fn mean_gap_is_the_true_mean() {
        assert_eq!(mean_gap(&four()), 0.21875);
        assert_eq!(mean_gap(&[]), 0.0);
        let mut v = four();
        v.push(m(4, 0.1, f32::INFINITY, 0.1, 0.2, true));
        assert_eq!(mean_gap(&v), 0.21875);
    }

    #[test]
    fn legacy_tau_is_about_last_gap_over_n() {
        // τ1 = 0.5/4 = 0.125; τ2 = (0.125+0.25)/4 = 0.09375;
        // τ3 = (0.09375+0.125)/4 = 0.0546875; τ4 = (0.0546875+0)/4 = 0.013671875.
        assert_eq!(legacy_tau(&four()), 0.013671875);
        // With many matches τ ≈ g_N / N, far below the mean gap.
        let many: Vec<NnMatch> = (0..1000)
            .map(|i| m(i, 0.5, 0.5 + 0.15 * ((i % 7) as f32 + 1.0) / 4.0, 0.5, 0.7, true))
            .collect();
        let (tau, last) = (legacy_tau(&many), forward_gap(&many[999]));
        assert!((tau - last / 1000.0).abs() < 1e-2 * last / 1000.0, "{tau} vs {}", last / 1000.0);
        assert!(tau < mean_gap(&many) / 100.0);
    }

    #[test]
    fn paper_mode_keeps_mutual_matches_above_the_mean_gap() {
        let mut v = four();
        v[0].mutual = false;
        // Gaps 0.5 (not mutual), 0.25, 0.125, 0 with τ = 0.21875: only query 1 passes.
        let kept = adaptive_distance_filter(&v, AdfMode::Paper);
        assert_eq!(kept.iter().map(|k| k.query).collect::<Vec<_>>(), vec![1]);
        // The reverse gap does not matter in paper mode.
        v[1].reverse_second_distance = v[1].reverse_distance;
        assert_eq!(adaptive_distance_filter(&v, AdfMode::Paper).len(), 1);
    }

    #[test]
    fn legacy_mode_tests_both_gaps_and_mutuality() {
        let mut v = four();
        // τ ≈ 0.0137: queries 0, 1, 2 pass, 3 (zero gap) fails.
        let kept = adaptive_distance_filter(&v, AdfMode::Legacy);
        assert_eq!(kept.iter().map(|k| k.query).collect::<Vec<_>>(), vec![0, 1, 2]);
        v[1].reverse_second_distance = v[1].reverse_distance + 0.01;
        v[2].mutual = false;
        let kept = adaptive_distance_filter(&v, AdfMode::Legacy);
        assert_eq!(kept.iter().map(|k| k.query).collect::<Vec<_>>(), vec![0]);
    }

    #[test]
    fn off_mode_is_mutual_nn() {
        let mut v = four();
        v[2].mutual = false;
        let kept = adaptive_distance_filter(&v, AdfMode::Off);
        assert_eq!(kept.iter().map(|k| k.query).collect::<Vec<_>>(), vec![0, 1, 3]);
        assert!(adaptive_distance_filter(&[], AdfMode::Paper).is_empty());
    }

    #[test]
    fn names_round_trip() {
        for mode in AdfMode::ALL {
            assert_eq!(mode.to_string().parse::<AdfMode>().unwrap(), mode);
            assert_eq!(serde_json::to_string(&mode).unwrap(), format!("\"{mode}\""));
        }
        assert!("mean".parse::<AdfMode>().is_err());
        assert_eq!(AdfMode::default(), AdfMode::Legacy);
    }
}

//! Choosing the tile side for the user (`skyloc bundle --tile-side-m auto`,
//! and the page's region build).
//!
//! A photo is matched against tiles of about its own ground footprint: the
//! localizer describes the whole photo in overlapping crops at the tile's
//! scale, so a tile that fits inside the footprint is seen whole by some
//! crop, while a tile much larger than the footprint is mostly ground the
//! photo never saw (on Brighton's 40 m flight, footprint 68 m × 38 m, tiles
//! of 30–40 m localized 11 of 12 photos and 100 m tiles 8; see
//! `docs/results.md`). So the side is the footprint's *short* side, rounded
//! to [`AUTO_SIDE_STEP_M`].
//!
//! Without photos to measure, a region is cut at several sides
//! ([`AUTO_SIDES_WITHOUT_PHOTOS_M`]), and the localizer tries the level
//! nearest each photo's footprint first ([`crate::pipeline::localize`]'s
//! scale levels): a build that costs more, for a region that serves flights
//! from 30 m to 300 m up.

/// Tile sides, metres, of a region cut without photos to choose from: about
/// the short footprint side of a nadir photo with a 70–80° field of view from
/// 25–40 m, 60–100 m and 150–250 m up.
pub const AUTO_SIDES_WITHOUT_PHOTOS_M: [f64; 3] = [40.0, 100.0, 250.0];

/// A chosen side is rounded to a multiple of this, metres (at least one step).
pub const AUTO_SIDE_STEP_M: f64 = 10.0;

/// Photos whose chosen sides lie within this ratio of a group's smallest
/// share that group's side (its median): a flight at one altitude gives one
/// side, though its photos' recorded altitudes vary by a few metres.
pub const AUTO_SIDE_GROUP_RATIO: f64 = 1.3;

/// At most this many sides are chosen from photos (the most populous
/// groups): every side is a full cut of the region, in build time and storage.
pub const MAX_AUTO_SIDES: usize = 3;

/// Why the sides are what they are.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "basis")]
pub enum SideBasis {
    /// From the footprints of `photos` photos (of `offered` offered; the
    /// others had no usable altitude or were not nadir).
    Photos {
        /// Photos with a footprint.
        photos: usize,
        /// Photos offered.
        offered: usize,
    },
    /// No photo had a footprint: [`AUTO_SIDES_WITHOUT_PHOTOS_M`].
    Default {
        /// Photos offered (none of them had a footprint).
        offered: usize,
    },
}

/// The tile sides chosen for a region.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AutoSides {
    /// Ground sides, metres, ascending.
    pub sides_m: Vec<f64>,
    /// How they were chosen.
    #[serde(flatten)]
    pub basis: SideBasis,
}

/// The side for one photo whose ground footprint's short side is
/// `short_side_m` metres: rounded to [`AUTO_SIDE_STEP_M`], within the
/// accepted tile sides.
pub fn side_for_footprint(short_side_m: f64) -> f64 {
    use super::tiling::{MAX_TILE_SIDE_M, MIN_TILE_SIDE_M};
    let steps = (short_side_m / AUTO_SIDE_STEP_M).round().max(1.0);
    (steps * AUTO_SIDE_STEP_M).clamp(MIN_TILE_SIDE_M, MAX_TILE_SIDE_M)
}

/// The tile sides for photos with ground footprints whose short sides are
/// `short_sides_m` (metres; `offered` photos were looked at, the rest had no
/// footprint). Non-finite or non-positive values are ignored.
///
/// ```
/// use skyloc::region::tile_side::{auto_sides, SideBasis, AUTO_SIDES_WITHOUT_PHOTOS_M};
///
/// // A 40 m flight: footprints 37–39 m on their short side.
/// let s = auto_sides(&[37.6, 38.2, 38.9], 3);
/// assert_eq!(s.sides_m, vec![40.0]);
/// assert_eq!(s.basis, SideBasis::Photos { photos: 3, offered: 3 });
///
/// // No photo had a footprint: several sides.
/// assert_eq!(auto_sides(&[], 5).sides_m, AUTO_SIDES_WITHOUT_PHOTOS_M.to_vec());
/// ```
pub fn auto_sides(short_sides_m: &[f64], offered: usize) -> AutoSides {
    let mut sides: Vec<f64> = short_sides_m
        .iter()
        .filter(|s| s.is_finite() && **s > 0.0)
        .map(|&s| side_for_footprint(s))
        .collect();
    if sides.is_empty() {
        return AutoSides {
            sides_m: AUTO_SIDES_WITHOUT_PHOTOS_M.to_vec(),
            basis: SideBasis::Default { offered },
        };
    }
    let photos = sides.len();
    sides.sort_by(f64::total_cmp);
    let mut groups: Vec<Vec<f64>> = Vec::new();
    for s in sides {
        match groups.last_mut() {
            Some(g) if s <= g[0] * AUTO_SIDE_GROUP_RATIO => g.push(s),
            _ => groups.push(vec![s]),
        }
    }
    // The most populous groups (ties: the finer), then ascending.
    groups.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].total_cmp(&b[0])));
    groups.truncate(MAX_AUTO_SIDES);
    let mut chosen: Vec<f64> = groups.iter().map(|g| g[g.len() / 2]).collect();
    chosen.sort_by(f64::total_cmp);
    chosen.dedup();
    AutoSides { sides_m: chosen, basis: SideBasis::Photos { photos, offered } }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_side_is_the_short_footprint_side_rounded_to_ten_metres() {
        assert_eq!(side_for_footprint(38.2), 40.0);
        assert_eq!(side_for_footprint(96.0), 100.0);
        assert_eq!(side_for_footprint(2.0), 10.0);
        assert_eq!(side_for_footprint(1e9), crate::region::tiling::MAX_TILE_SIDE_M);
    }

    #[test]
    fn two_altitudes_give_two_sides_and_outliers_do_not_add_a_fourth() {
        let s = auto_sides(&[38.0, 39.0, 40.0, 95.0, 97.0, 101.0, 400.0, 1000.0, 2000.0], 9);
        assert_eq!(s.sides_m, vec![40.0, 100.0, 400.0]);
        assert_eq!(s.basis, SideBasis::Photos { photos: 9, offered: 9 });
    }

    #[test]
    fn unusable_footprints_fall_back_to_the_default_sides() {
        let s = auto_sides(&[f64::NAN, -3.0, 0.0], 4);
        assert_eq!(s.sides_m, AUTO_SIDES_WITHOUT_PHOTOS_M.to_vec());
        assert_eq!(s.basis, SideBasis::Default { offered: 4 });
    }
}

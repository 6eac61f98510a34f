//! The recorded height and heading a nadir hypothesis must agree with.

// Negated comparisons (`!(x > 0.0)`) are deliberate, as in `pnp`: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub use crate::geometry::angle::axis_difference_deg;
use crate::{Error, Result};

/// What the photo's metadata says about the pose, used to restrict the
/// nadir solver's RANSAC hypotheses. Recorded attitude and altitude then
/// steer the search instead of only vetoing its winner: a consensus that
/// contradicts them (often a handful of chance inliers) cannot hide a
/// consistent one with fewer inliers, and is never the answer.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NadirPrior {
    /// `[lowest, highest]` camera height above the points' plane, metres.
    pub height_range_m: Option<[f64; 2]>,
    /// Heading axis `(axis_deg, tolerance_deg)`: the heading
    /// ([`crate::geometry::pnp::Pose::heading_deg`]) must lie within `tolerance_deg`
    /// of `axis_deg` or of `axis_deg + 180°` (DJI yaw tags are sometimes
    /// 180° off).
    pub heading_axis_deg: Option<(f64, f64)>,
}

impl NadirPrior {
    pub(super) fn check(&self) -> Result<()> {
        if let Some([lo, hi]) = self.height_range_m {
            if !(lo >= 0.0 && lo <= hi && hi.is_finite()) {
                return Err(Error::bad_input(
                    "PnP height range",
                    format!("[{lo}, {hi}] m must be finite with 0 ≤ lowest ≤ highest"),
                ));
            }
        }
        if let Some((axis, tol)) = self.heading_axis_deg {
            if !(axis.is_finite() && (0.0..=90.0).contains(&tol)) {
                return Err(Error::bad_input(
                    "PnP heading prior",
                    format!("axis {axis}° must be finite and tolerance {tol}° within [0, 90]"),
                ));
            }
        }
        Ok(())
    }

    /// Whether a camera `height_m` above the plane with `heading_deg` agrees.
    pub fn admits(&self, height_m: f64, heading_deg: f64) -> bool {
        let height_ok = self.height_range_m.is_none_or(|[lo, hi]| (lo..=hi).contains(&height_m));
        let heading_ok = self
            .heading_axis_deg
            .is_none_or(|(axis, tol)| axis_difference_deg(heading_deg, axis) <= tol);
        height_ok && heading_ok
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prior_admits_the_height_range_and_both_ends_of_the_heading_axis() {
        let p =
            NadirPrior { height_range_m: Some([30.0, 50.0]), heading_axis_deg: Some((45.0, 15.0)) };
        assert!(
            p.admits(40.0, 225.0 + 14.0) && !p.admits(40.0, 45.0 + 16.0) && !p.admits(51.0, 45.0)
        );
    }
}

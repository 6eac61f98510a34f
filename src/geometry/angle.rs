//! Angles in degrees: wrapping and differences between directions.
//!
//! Plain `%`, `rem_euclid` and comparisons, so native and `wasm32` builds
//! give identical bits.

/// Degrees in a full turn.
pub const FULL_TURN_DEG: f64 = 360.0;

/// Degrees in a half turn (the period of an axis).
pub const HALF_TURN_DEG: f64 = 180.0;

/// `a` wrapped into `[0, 360)` degrees.
///
/// A tiny negative `a` whose wrap would round to 360 gives 0, so the result
/// is always below 360.
pub fn wrap_degrees(a: f64) -> f64 {
    let w = a % FULL_TURN_DEG;
    let w = if w < 0.0 { w + FULL_TURN_DEG } else { w };
    if w >= FULL_TURN_DEG {
        0.0
    } else {
        w
    }
}

/// Smallest angle in degrees between directions `a` and `b`, in `[0, 180]`.
pub fn angle_difference_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(FULL_TURN_DEG);
    d.min(FULL_TURN_DEG - d)
}

/// Smallest angle in degrees between direction `a` and the axis through
/// `b` (both `b` and `b + 180°`), in `[0, 90]`.
pub fn axis_difference_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(HALF_TURN_DEG);
    d.min(HALF_TURN_DEG - d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping_stays_in_a_full_turn() {
        assert_eq!(wrap_degrees(0.0), 0.0);
        assert_eq!(wrap_degrees(360.0), 0.0);
        assert_eq!(wrap_degrees(-90.0), 270.0);
        assert_eq!(wrap_degrees(725.0), 5.0);
        assert_eq!(wrap_degrees(-1e-20), 0.0);
    }

    #[test]
    fn direction_differences_fold_the_full_turn() {
        assert_eq!(angle_difference_deg(10.0, 350.0), 20.0);
        assert_eq!(angle_difference_deg(350.0, 10.0), 20.0);
        assert_eq!(angle_difference_deg(0.0, 180.0), 180.0);
        assert_eq!(angle_difference_deg(-30.0, 30.0), 60.0);
    }

    #[test]
    fn axis_difference_folds_the_180_degree_flip() {
        assert_eq!(axis_difference_deg(40.0, 40.0), 0.0);
        assert!((axis_difference_deg(42.3, -140.0) - 2.3).abs() < 1e-9);
        assert!((axis_difference_deg(10.0, 350.0) - 20.0).abs() < 1e-9);
        assert!((axis_difference_deg(100.0, 10.0) - 90.0).abs() < 1e-9);
        assert!((axis_difference_deg(-170.0, 20.0) - 10.0).abs() < 1e-9);
    }
}

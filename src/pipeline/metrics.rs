//! Recall@N, position-error statistics (spec §7.1, §9 row 20) and how well
//! a fix's covariance covers its error.
//!
//! Recall follows the intended (Patch-NetVLAD) definition, not the reference
//! code's: a query counts for every `N ≥` the 1-based rank of its first
//! positive. Positives are the database entries whose planar position (UTM
//! easting, northing, metres) lies within the radius of the query's, boundary
//! inclusive, computed from the same table that defines the database indices.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::error::{Error, Result};

/// The N of Recall@N reported by the paper and the reference code (spec §7.1).
pub const RECALL_N_VALUES: [usize; 5] = [1, 5, 10, 20, 50];

/// Positive radii in metres (planar UTM distance, spec §7.1 `posDistThr`).
pub const RECALL_RADII_M: [f64; 2] = [20.0, 50.0];

/// Largest coordinate magnitude accepted for positions, in metres (UTM values
/// are below 1e7; the k-d tree reserves `f64::MAX` as a sentinel).
pub const MAX_POSITION_ABS_M: f64 = 1e12;

fn check_positions(what: &str, pts: &[[f64; 2]]) -> Result<()> {
    match pts
        .iter()
        .position(|p| !(p[0].abs() <= MAX_POSITION_ABS_M && p[1].abs() <= MAX_POSITION_ABS_M))
    {
        Some(i) => {
            Err(Error::bad_input(what, format!("position {i} is not finite or out of range")))
        }
        None => Ok(()),
    }
}

/// Recall@N for each `N` of `n_values`: the fraction of queries with a
/// positive among their first `N` ranked database indices.
///
/// * `ranked[q]`: database indices for query `q`, best first; lists may be
///   shorter than `N` (a missing entry never hits) and need not be distinct.
/// * `query_positions_m[q]`, `database_positions_m[d]`: planar positions in metres.
/// * `radius_m`: positive radius in metres, inclusive (`distance ≤ radius`).
///
/// Errors ([`Error::BadInput`]): no queries, `ranked.len() !=
/// query_positions_m.len()`, a ranked index outside the database, an `N` of
/// 0, a negative or non-finite radius, or a non-finite position.
pub fn recall_at_n(
    ranked: &[Vec<usize>],
    query_positions_m: &[[f64; 2]],
    database_positions_m: &[[f64; 2]],
    n_values: &[usize],
    radius_m: f64,
) -> Result<Vec<f64>> {
    if ranked.is_empty() {
        return Err(Error::bad_input("recall", "there are no queries"));
    }
    if ranked.len() != query_positions_m.len() {
        return Err(Error::bad_input(
            "recall",
            format!(
                "{} ranked lists but {} query positions",
                ranked.len(),
                query_positions_m.len()
            ),
        ));
    }
    if n_values.contains(&0) {
        return Err(Error::bad_input("recall", "N must be at least 1"));
    }
    if !(radius_m.is_finite() && radius_m >= 0.0) {
        return Err(Error::bad_input(
            "recall",
            format!("radius {radius_m} m is not a non-negative number"),
        ));
    }
    check_positions("recall query positions", query_positions_m)?;
    check_positions("recall database positions", database_positions_m)?;
    let nd = database_positions_m.len();
    if let Some((q, &d)) =
        ranked.iter().enumerate().find_map(|(q, l)| l.iter().find(|&&d| d >= nd).map(|d| (q, d)))
    {
        return Err(Error::bad_input(
            "recall",
            format!("query {q} ranks database index {d}, but the database has {nd} entries"),
        ));
    }

    let tree = if nd == 0 {
        None
    } else {
        Some(
            ImmutableKdTree::<f64, 2>::new_from_slice(database_positions_m)
                .map_err(|e| Error::bad_input("recall database", e.to_string()))?,
        )
    };
    let r2 = radius_m * radius_m;
    let mut hits = vec![0usize; n_values.len()];
    let mut positive = vec![false; nd];
    for (list, qp) in ranked.iter().zip(query_positions_m) {
        let Some(tree) = &tree else { break };
        let found = tree.query(qp).within::<SquaredEuclidean<f64>>(r2).unsorted().execute();
        for r in &found {
            if let Some(p) = positive.get_mut(r.item as usize) {
                *p = true;
            }
        }
        let first = list.iter().position(|&d| positive.get(d).copied().unwrap_or(false));
        if let Some(rank) = first {
            for (h, &n) in hits.iter_mut().zip(n_values) {
                if rank < n {
                    *h += 1;
                }
            }
        }
        for r in &found {
            if let Some(p) = positive.get_mut(r.item as usize) {
                *p = false;
            }
        }
    }
    let nq = ranked.len() as f64;
    Ok(hits.into_iter().map(|h| h as f64 / nq).collect())
}

/// Summary of localization errors over a query set.
///
/// The metre fields are `None` when no query was localized, so the struct
/// never holds NaN.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ErrorStats {
    /// Number of queries.
    pub queries: usize,
    /// Number of queries with a (finite, non-negative) error.
    pub localized: usize,
    /// `100 · localized / queries` (0 when there are no queries).
    pub percent_localized: f64,
    /// Mean error in metres.
    pub mean_m: Option<f64>,
    /// Median error in metres (mean of the two middle values for an even count).
    pub median_m: Option<f64>,
    /// Root mean square error in metres.
    pub rmse_m: Option<f64>,
    /// Largest error in metres.
    pub max_m: Option<f64>,
}

/// Statistics of `errors_m` (one entry per query, metres; `None` = not
/// localized). A non-finite or negative error counts as not localized.
pub fn error_stats(errors_m: &[Option<f64>]) -> ErrorStats {
    let mut e: Vec<f64> =
        errors_m.iter().flatten().copied().filter(|v| v.is_finite() && *v >= 0.0).collect();
    e.sort_by(f64::total_cmp);
    let queries = errors_m.len();
    let localized = e.len();
    let percent_localized =
        if queries == 0 { 0.0 } else { 100.0 * localized as f64 / queries as f64 };
    let n = localized as f64;
    let mean_m = (localized > 0).then(|| e.iter().sum::<f64>() / n);
    let rmse_m = (localized > 0).then(|| (e.iter().map(|v| v * v).sum::<f64>() / n).sqrt());
    let median_m = match localized {
        0 => None,
        k if k % 2 == 1 => e.get(k / 2).copied(),
        k => match (e.get(k / 2 - 1), e.get(k / 2)) {
            (Some(a), Some(b)) => Some(0.5 * (a + b)),
            _ => None,
        },
    };
    let max_m = e.last().copied();
    ErrorStats { queries, localized, percent_localized, mean_m, median_m, rmse_m, max_m }
}

/// How far an estimated camera pose is from a ground-truth one, both in the
/// same metric world frame (x east, y north, z up, metres).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PoseError {
    /// 3-D distance between the camera centres, metres.
    pub centre_m: f64,
    /// Horizontal (x, y) distance between the centres, metres.
    pub horizontal_m: f64,
    /// Estimated minus true centre, x and y (east and north), metres: with a
    /// reported covariance, [`mahalanobis_2d`] of it says whether the
    /// reported ellipse holds the truth.
    pub horizontal_en_m: [f64; 2],
    /// Estimated minus true centre height, metres.
    pub height_m: f64,
    /// Angle of the relative rotation `R_est · R_trueᵀ`, degrees in `[0, 180]`.
    pub rotation_deg: f64,
}

/// The camera centre `−Rᵀt` of a world → camera pose `x_cam = R·X + t`.
pub fn camera_centre(rotation_w2c: &[[f64; 3]; 3], translation: &[f64; 3]) -> [f64; 3] {
    let r = rotation_w2c;
    std::array::from_fn(|j| -(0..3).map(|i| r[i][j] * translation[i]).sum::<f64>())
}

/// [`PoseError`] of an estimate (camera centre and world → camera rotation)
/// against the truth (centre and rotation), all in one world frame.
pub fn pose_error(
    centre: [f64; 3],
    rotation_w2c: &[[f64; 3]; 3],
    true_centre: [f64; 3],
    true_rotation_w2c: &[[f64; 3]; 3],
) -> PoseError {
    let d: [f64; 3] = std::array::from_fn(|i| centre[i] - true_centre[i]);
    // trace(R_est · R_trueᵀ) = Σ_ij R_est[i][j] · R_true[i][j].
    let trace: f64 = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| rotation_w2c[i][j] * true_rotation_w2c[i][j])
        .sum();
    let cos = ((trace - 1.0) / 2.0).clamp(-1.0, 1.0);
    PoseError {
        centre_m: libm::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]),
        horizontal_m: libm::hypot(d[0], d[1]),
        horizontal_en_m: [d[0], d[1]],
        height_m: d[2],
        rotation_deg: libm::acos(cos).to_degrees(),
    }
}

/// χ² quantile of 2 degrees of freedom at 95 % (−2 ln 0.05): a 2-D error
/// lies inside its 95 % ellipse iff its squared Mahalanobis distance is at
/// most this.
pub const CHI2_2DOF_95: f64 = 5.991_464_547_107_979;

/// The Mahalanobis distance `√(eᵀ Σ⁻¹ e)` of the east/north error
/// `error_en_m` (metres) under covariance `cov_en_m2` (m²): how many
/// standard deviations the error is along its own direction. `None` when
/// the covariance is not positive definite or a value is not finite.
pub fn mahalanobis_2d(error_en_m: [f64; 2], cov_en_m2: [[f64; 2]; 2]) -> Option<f64> {
    let [[a, b], [c, d]] = cov_en_m2;
    let b = 0.5 * (b + c);
    let det = a * d - b * b;
    if !(a > 0.0 && det > 0.0 && det.is_finite()) {
        return None;
    }
    let [x, y] = error_en_m;
    let q = (d * x * x - 2.0 * b * x * y + a * y * y) / det;
    q.is_finite().then(|| q.max(0.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mahalanobis_distance_follows_the_covariance() {
        assert_eq!(mahalanobis_2d([3.0, 4.0], [[1.0, 0.0], [0.0, 1.0]]), Some(5.0));
        assert_eq!(mahalanobis_2d([2.0, 3.0], [[4.0, 0.0], [0.0, 9.0]]), Some(2f64.sqrt()));
        // Correlated: along the long axis (1, 1)/√2 the variance is 1 + 0.8 = 1.8.
        let d = mahalanobis_2d([1.0, 1.0], [[1.0, 0.8], [0.8, 1.0]]).unwrap();
        assert!((d - (2.0f64 / 1.8).sqrt()).abs() < 1e-12, "{d}");
        assert_eq!(mahalanobis_2d([1.0, 0.0], [[1.0, 1.0], [1.0, 1.0]]), None);
        assert_eq!(mahalanobis_2d([1.0, 0.0], [[0.0, 0.0], [0.0, 0.0]]), None);
        assert_eq!(mahalanobis_2d([f64::NAN, 0.0], [[1.0, 0.0], [0.0, 1.0]]), None);
        assert!((CHI2_2DOF_95 - (-2.0 * 0.05f64.ln())).abs() < 1e-12);
    }

    /// Database on a line, 10 m apart: entry d at (10·d, 0).
    fn db(n: usize) -> Vec<[f64; 2]> {
        (0..n).map(|d| [10.0 * d as f64, 0.0]).collect()
    }

    #[test]
    fn hand_computed_recall_table() {
        let database = db(60);
        // Query q sits on database entry p_q; with radius 4 m only p_q is positive.
        // Ranks of the first hit: q0 → 1, q1 → 3, q2 → 7, q3 → 15, q4 → 40, q5 → never.
        let truth = [0usize, 5, 9, 20, 33, 50];
        let queries: Vec<[f64; 2]> = truth.iter().map(|&p| database[p]).collect();
        let place = |p: usize, rank: usize| -> Vec<usize> {
            let mut l: Vec<usize> = (0..60).filter(|&d| d != p).take(49).collect();
            l.insert(rank - 1, p);
            l
        };
        let mut ranked = vec![place(0, 1), place(5, 3), place(9, 7), place(20, 15), place(33, 40)];
        ranked.push((0..50).filter(|&d| d != 50).collect());
        let r = recall_at_n(&ranked, &queries, &database, &RECALL_N_VALUES, 4.0).unwrap();
        let sixth = 1.0 / 6.0;
        let expect = [sixth, 2.0 * sixth, 3.0 * sixth, 4.0 * sixth, 5.0 * sixth];
        for (a, b) in r.iter().zip(expect) {
            assert!((a - b).abs() < 1e-12, "{r:?}");
        }
    }

    #[test]
    fn queries_beyond_the_fifth_are_counted() {
        // The reference code's index bug only ever counted the first ≤ 5 queries.
        let database = db(20);
        let queries: Vec<[f64; 2]> = (0..10).map(|q| database[q]).collect();
        let ranked: Vec<Vec<usize>> =
            (0..10).map(|q| if q >= 5 { vec![q] } else { vec![19] }).collect();
        let r = recall_at_n(&ranked, &queries, &database, &[1, 5], 1.0).unwrap();
        assert_eq!(r, vec![0.5, 0.5]);
    }

    #[test]
    fn radius_is_inclusive_and_lists_may_be_short() {
        let database = vec![[3.0, 4.0], [100.0, 0.0]];
        let queries = vec![[0.0, 0.0]];
        assert_eq!(recall_at_n(&[vec![0]], &queries, &database, &[1], 5.0).unwrap(), vec![1.0]);
        assert_eq!(recall_at_n(&[vec![0]], &queries, &database, &[1], 4.999).unwrap(), vec![0.0]);
        assert_eq!(
            recall_at_n(&[vec![1, 0]], &queries, &database, &[1, 2, 50], 5.0).unwrap(),
            vec![0.0, 1.0, 1.0]
        );
        assert_eq!(
            recall_at_n(&[vec![]], &queries, &database, &[1, 50], 5.0).unwrap(),
            vec![0.0, 0.0]
        );
        // Several database entries at one spot, all positive.
        let dup = vec![[1.0, 1.0]; 40];
        assert_eq!(recall_at_n(&[vec![39]], &queries, &dup, &[1], 2.0).unwrap(), vec![1.0]);
    }

    #[test]
    fn utm_magnitudes_and_both_radii() {
        let database = vec![[500_000.0, 4_000_000.0], [500_030.0, 4_000_000.0]];
        let queries = vec![[500_000.0, 4_000_040.0]];
        let r20 =
            recall_at_n(&[vec![1, 0]], &queries, &database, &[1, 2], RECALL_RADII_M[0]).unwrap();
        let r50 =
            recall_at_n(&[vec![1, 0]], &queries, &database, &[1, 2], RECALL_RADII_M[1]).unwrap();
        assert_eq!(r20, vec![0.0, 0.0]);
        assert_eq!(r50, vec![1.0, 1.0]);
    }

    #[test]
    fn bad_recall_inputs() {
        let d = db(3);
        let q = vec![[0.0, 0.0]];
        assert!(recall_at_n(&[], &[], &d, &[1], 1.0).is_err());
        assert!(recall_at_n(&[vec![0], vec![1]], &q, &d, &[1], 1.0).is_err());
        assert!(recall_at_n(&[vec![3]], &q, &d, &[1], 1.0).is_err());
        assert!(recall_at_n(&[vec![0]], &q, &d, &[0], 1.0).is_err());
        assert!(recall_at_n(&[vec![0]], &q, &d, &[1], -1.0).is_err());
        assert!(recall_at_n(&[vec![0]], &[[f64::NAN, 0.0]], &d, &[1], 1.0).is_err());
        assert_eq!(recall_at_n(&[vec![]], &q, &[], &[1], 1.0).unwrap(), vec![0.0]);
    }

    #[test]
    fn error_statistics() {
        let s = error_stats(&[Some(3.0), None, Some(4.0), Some(12.0), Some(f64::NAN), Some(1.0)]);
        assert_eq!((s.queries, s.localized), (6, 4));
        assert!((s.percent_localized - 200.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.mean_m, Some(5.0));
        assert_eq!(s.median_m, Some(3.5));
        assert_eq!(s.rmse_m, Some((170.0f64 / 4.0).sqrt()));
        assert_eq!(s.max_m, Some(12.0));
        let odd = error_stats(&[Some(2.0), Some(9.0), Some(1.0)]);
        assert_eq!(odd.median_m, Some(2.0));
        let none = error_stats(&[None, None]);
        assert_eq!(
            (none.localized, none.percent_localized, none.mean_m, none.max_m),
            (0, 0.0, None, None)
        );
        assert_eq!(error_stats(&[]).percent_localized, 0.0);
    }

    #[test]
    fn pose_error_of_a_known_offset_and_rotation() {
        // R_true = identity; R_est = rotation of 30° about z.
        let (c, sn) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let est = [[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]];
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let e = pose_error([3.0, 4.0, 12.0], &est, [0.0, 0.0, 0.0], &id);
        assert!((e.centre_m - 13.0).abs() < 1e-12 && (e.horizontal_m - 5.0).abs() < 1e-12);
        assert!((e.height_m - 12.0).abs() < 1e-12);
        assert!((e.rotation_deg - 30.0).abs() < 1e-9, "{e:?}");
        assert!(pose_error([0.0; 3], &id, [0.0; 3], &id).rotation_deg.abs() < 1e-6);
    }

    #[test]
    fn camera_centre_inverts_the_translation() {
        // Nadir camera (x east, y south, z down) 60 m above (10, 20).
        let r = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        let centre = [10.0, 20.0, 60.0];
        let t: [f64; 3] =
            std::array::from_fn(|i| -(0..3).map(|j| r[i][j] * centre[j]).sum::<f64>());
        assert_eq!(camera_centre(&r, &t), centre);
    }
}

//! Exact linear assignment (the "Hungarian" step of every matcher in the project).
//!
//! We use the `lsap` crate, a line-by-line port of SciPy's
//! `linear_sum_assignment` (Crouse's shortest augmenting path, a Jonker-Volgenant
//! variant). That matters beyond correctness: TrackEval, pycocotools-style
//! matchers and the authors' tracker all call SciPy, and when several
//! assignments are optimal (ties are common in HOTA's score matrices) the same
//! algorithm picks the same one, so our metrics reproduce TrackEval's exactly.
//! This module adds input validation with positions in the error, and a
//! pair-list API.

use thiserror::Error;

/// Why an assignment could not be computed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum AssignmentError {
    #[error("cost matrix has {len} entries but {rows} x {cols} were declared")]
    Shape {
        rows: usize,
        cols: usize,
        len: usize,
    },
    #[error("cost matrix entry ({row}, {col}) is {value}: costs must be finite")]
    NonFinite { row: usize, col: usize, value: f64 },
    #[error("the assignment problem is infeasible")]
    Infeasible,
}

/// Solves `min (or max) sum_k cost[rows_k, cols_k]` over one-to-one assignments.
///
/// `cost` is row-major, `rows x cols`, any aspect ratio. Exactly `min(rows, cols)`
/// pairs `(row, col)` are returned, sorted by row (SciPy's convention). Gating
/// (refusing pairs above a threshold) is the caller's job: put a large finite
/// cost on forbidden pairs and drop them from the result.
///
/// ```
/// use motdetr_geometry::linear_sum_assignment;
/// let cost = [4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0];
/// let pairs = linear_sum_assignment(&cost, 3, 3, false).unwrap();
/// assert_eq!(pairs, vec![(0, 1), (1, 0), (2, 2)]);
/// ```
pub fn linear_sum_assignment(
    cost: &[f64],
    rows: usize,
    cols: usize,
    maximize: bool,
) -> Result<Vec<(usize, usize)>, AssignmentError> {
    if cost.len() != rows * cols {
        return Err(AssignmentError::Shape {
            rows,
            cols,
            len: cost.len(),
        });
    }
    if rows == 0 || cols == 0 {
        return Ok(Vec::new());
    }
    if let Some(k) = cost.iter().position(|c| !c.is_finite()) {
        return Err(AssignmentError::NonFinite {
            row: k / cols,
            col: k % cols,
            value: cost[k],
        });
    }
    // lsap takes `&Vec<f64>`; the copy is O(rows * cols), negligible next to the solve.
    let owned = cost.to_vec();
    let (r, c) = lsap::solve(rows, cols, &owned, maximize).map_err(|e| match e {
        lsap::LSAPError::Infeasible => AssignmentError::Infeasible,
        lsap::LSAPError::Invalid => AssignmentError::NonFinite {
            row: 0,
            col: 0,
            value: f64::NAN,
        },
    })?;
    Ok(r.into_iter().zip(c).collect())
}

/// Total cost of a list of pairs (convenience for tests and callers).
pub fn assignment_cost(cost: &[f64], cols: usize, pairs: &[(usize, usize)]) -> f64 {
    pairs.iter().map(|&(r, c)| cost[r * cols + c]).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Best cost over all injective maps of the smaller side into the larger one.
    fn brute_force(cost: &[f64], rows: usize, cols: usize, maximize: bool) -> f64 {
        fn rec(
            cost: &[f64],
            rows: usize,
            cols: usize,
            r: usize,
            used: &mut Vec<bool>,
            acc: f64,
            best: &mut f64,
            maximize: bool,
        ) {
            if r == rows {
                if (maximize && acc > *best) || (!maximize && acc < *best) {
                    *best = acc;
                }
                return;
            }
            for c in 0..cols {
                if !used[c] {
                    used[c] = true;
                    rec(
                        cost,
                        rows,
                        cols,
                        r + 1,
                        used,
                        acc + cost[r * cols + c],
                        best,
                        maximize,
                    );
                    used[c] = false;
                }
            }
        }
        // Work on the orientation with rows <= cols.
        let (m, rr, cc) = if rows <= cols {
            (cost.to_vec(), rows, cols)
        } else {
            let mut t = vec![0.0; rows * cols];
            for i in 0..rows {
                for j in 0..cols {
                    t[j * rows + i] = cost[i * cols + j];
                }
            }
            (t, cols, rows)
        };
        let mut best = if maximize {
            f64::NEG_INFINITY
        } else {
            f64::INFINITY
        };
        rec(
            &m,
            rr,
            cc,
            0,
            &mut vec![false; cc],
            0.0,
            &mut best,
            maximize,
        );
        best
    }

    #[test]
    fn matches_brute_force_on_random_rectangular_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for trial in 0..600 {
            let rows = rng.random_range(1..=6);
            let cols = rng.random_range(1..=6);
            let maximize = trial % 2 == 0;
            // Mix continuous costs with small integers so ties occur.
            let cost: Vec<f64> = (0..rows * cols)
                .map(|_| {
                    if trial % 3 == 0 {
                        rng.random_range(0..4) as f64
                    } else {
                        rng.random::<f64>() * 10.0 - 3.0
                    }
                })
                .collect();
            let pairs = linear_sum_assignment(&cost, rows, cols, maximize).unwrap();
            assert_eq!(pairs.len(), rows.min(cols));
            let mut seen_r = vec![false; rows];
            let mut seen_c = vec![false; cols];
            for &(r, c) in &pairs {
                assert!(!seen_r[r] && !seen_c[c], "not one-to-one");
                seen_r[r] = true;
                seen_c[c] = true;
            }
            assert!(
                pairs.windows(2).all(|w| w[0].0 < w[1].0),
                "pairs sorted by row"
            );
            let got = assignment_cost(&cost, cols, &pairs);
            let want = brute_force(&cost, rows, cols, maximize);
            assert!(
                (got - want).abs() < 1e-9,
                "trial {trial}: {got} vs {want} ({rows}x{cols})"
            );
        }
    }

    #[test]
    fn empty_and_bad_inputs() {
        assert!(linear_sum_assignment(&[], 0, 5, false).unwrap().is_empty());
        assert!(linear_sum_assignment(&[], 3, 0, true).unwrap().is_empty());
        assert_eq!(
            linear_sum_assignment(&[1.0, 2.0, 3.0], 2, 2, false),
            Err(AssignmentError::Shape {
                rows: 2,
                cols: 2,
                len: 3
            })
        );
        match linear_sum_assignment(&[1.0, f64::NAN, 3.0, 4.0], 2, 2, false) {
            Err(AssignmentError::NonFinite { row: 0, col: 1, .. }) => {}
            other => panic!("expected NonFinite at (0, 1), got {other:?}"),
        }
        assert!(matches!(
            linear_sum_assignment(&[1.0, f64::INFINITY], 1, 2, false),
            Err(AssignmentError::NonFinite { row: 0, col: 1, .. })
        ));
    }

    #[test]
    fn tall_matrix_pairs_sorted_by_row() {
        // 3 rows, 1 column: only the cheapest row is assigned.
        let pairs = linear_sum_assignment(&[5.0, 1.0, 3.0], 3, 1, false).unwrap();
        assert_eq!(pairs, vec![(1, 0)]);
    }
}

//! Exact linear assignment (the "Hungarian" step of every matcher in the project).
//!
//! The algorithm is SciPy's `linear_sum_assignment`: Crouse's shortest augmenting
//! path (a Jonker-Volgenant variant), with SciPy's tie-breaking. That matters
//! beyond correctness: TrackEval and the authors' tracker call SciPy, and when
//! several assignments are optimal (ties are common in HOTA's score matrices) the
//! same algorithm with the same visiting order picks the same one, so our metrics
//! reproduce TrackEval's exactly.
//!
//! Why written here rather than taken from a crate: `lsap` is a faithful port of
//! SciPy's code and gives the same assignments, but it indexes `Vec`s with bounds
//! checks in the inner loop and was 4-18 % slower than SciPy itself on 200 x 200 and
//! 500 x 40 matrices (crates/track/benches). This module is the same algorithm over
//! slices (row slices hoisted out of the inner loop); the tests check it returns
//! the identical pairs to `lsap` (ties included) and the optimum by brute force.
//! `pathfinding`'s Kuhn-Munkres needs integer weights, and `lapjv` square matrices.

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
    Ok(solve_finite(cost, rows, cols, maximize))
}

/// Crouse's shortest augmenting path on a finite `rows x cols` matrix, as SciPy's
/// `rectangular_lsap.cpp` does it (same transposition, same reverse visiting order of
/// the columns, same preference for a free column among equally short paths).
fn solve_finite(cost: &[f64], rows: usize, cols: usize, maximize: bool) -> Vec<(usize, usize)> {
    // Work on the wide orientation (nr <= nc), negated for maximisation.
    let transpose = cols < rows;
    let (nr, nc) = if transpose {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let sign = if maximize { -1.0 } else { 1.0 };
    let c: std::borrow::Cow<[f64]> = if transpose {
        let mut t = vec![0.0; rows * cols];
        for i in 0..rows {
            for j in 0..cols {
                t[j * rows + i] = sign * cost[i * cols + j];
            }
        }
        t.into()
    } else if maximize {
        cost.iter().map(|v| -v).collect::<Vec<_>>().into()
    } else {
        cost.into()
    };

    const NONE: usize = usize::MAX;
    let mut u = vec![0.0f64; nr]; // row duals
    let mut v = vec![0.0f64; nc]; // column duals
    let mut shortest = vec![f64::INFINITY; nc];
    let mut path = vec![NONE; nc];
    let mut col4row = vec![NONE; nr];
    let mut row4col = vec![NONE; nc];
    let mut row_seen = vec![false; nr];
    let mut col_seen = vec![false; nc];
    let mut remaining = vec![0usize; nc];

    for cur_row in 0..nr {
        // Dijkstra-like search for the shortest augmenting path from `cur_row`.
        let mut min_val = 0.0f64;
        let mut num_remaining = nc;
        // Reverse order so that a constant matrix yields the identity (SciPy #11602).
        for (it, r) in remaining.iter_mut().enumerate() {
            *r = nc - it - 1;
        }
        row_seen.fill(false);
        col_seen.fill(false);
        shortest.fill(f64::INFINITY);
        let mut i = cur_row;
        let mut sink = NONE;
        while sink == NONE {
            row_seen[i] = true;
            let row = &c[i * nc..(i + 1) * nc];
            let ui = u[i];
            let mut index = NONE;
            let mut lowest = f64::INFINITY;
            for (it, &j) in remaining[..num_remaining].iter().enumerate() {
                let r = min_val + row[j] - ui - v[j];
                if r < shortest[j] {
                    path[j] = i;
                    shortest[j] = r;
                }
                // Among equally short paths prefer one ending in a free column.
                if shortest[j] < lowest || (shortest[j] == lowest && row4col[j] == NONE) {
                    lowest = shortest[j];
                    index = it;
                }
            }
            // All costs are finite, so every row reaches a free column: never infeasible.
            min_val = lowest;
            let j = remaining[index];
            if row4col[j] == NONE {
                sink = j;
            } else {
                i = row4col[j];
            }
            col_seen[j] = true;
            num_remaining -= 1;
            remaining[index] = remaining[num_remaining];
        }
        // Update the duals.
        u[cur_row] += min_val;
        for k in 0..nr {
            if row_seen[k] && k != cur_row {
                u[k] += min_val - shortest[col4row[k]];
            }
        }
        for j in 0..nc {
            if col_seen[j] {
                v[j] -= min_val - shortest[j];
            }
        }
        // Augment along the path.
        let mut j = sink;
        loop {
            let k = path[j];
            row4col[j] = k;
            std::mem::swap(&mut col4row[k], &mut j);
            if k == cur_row {
                break;
            }
        }
    }

    let mut pairs: Vec<(usize, usize)> = if transpose {
        (0..nr).map(|r| (col4row[r], r)).collect()
    } else {
        (0..nr).map(|r| (r, col4row[r])).collect()
    };
    pairs.sort_unstable();
    pairs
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
        #[allow(clippy::too_many_arguments)] // a plain recursive search; a struct would hide it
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
    fn identical_pairs_to_the_scipy_port_lsap_ties_included() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for trial in 0..400 {
            let rows = rng.random_range(1..=40);
            let cols = rng.random_range(1..=40);
            let maximize = trial % 2 == 1;
            let cost: Vec<f64> = (0..rows * cols)
                .map(|_| {
                    if trial % 3 == 0 {
                        rng.random_range(0..3) as f64
                    } else {
                        rng.random::<f64>()
                    }
                })
                .collect();
            let (r, c) = lsap::solve(rows, cols, &cost, maximize).unwrap();
            let want: Vec<(usize, usize)> = r.into_iter().zip(c).collect();
            let got = linear_sum_assignment(&cost, rows, cols, maximize).unwrap();
            assert_eq!(
                got, want,
                "trial {trial}: {rows}x{cols} maximize={maximize}"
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

//! The per-frame matching of HOTA and CLEAR: SciPy's answer, computed fast.
//!
//! TrackEval runs `scipy.optimize.linear_sum_assignment(-score)` on every frame's
//! dense `[num_gt, num_tracker]` score matrix and then keeps the assigned pairs
//! whose score is positive. Only those positive pairs influence any metric, and
//! they always form a maximum-weight matching of the graph of positive entries
//! (extending a matching with zero-score pairs never changes its total). So we
//! split the positive entries into connected components (an object that
//! overlaps nobody else is a one-edge component: the common case) and, for each
//! component, find its maximum-weight matching together with a **proof that it
//! is the unique one by a margin**:
//!
//! 1. a greedy matching (heaviest edges first) with an LP dual certificate:
//!    duals `u_i = lambda * w`, `v_j = (1 - lambda) * w` on the matched edges, 0 on
//!    unmatched vertices; if every unmatched edge has `u_i + v_j - w_ij > delta`,
//!    strict complementary slackness proves the matching optimal and every other
//!    matching lighter by more than `delta`;
//! 2. otherwise the component is solved with the SciPy port
//!    ([`motdetr_geometry::linear_sum_assignment`]) and checked the same way, then
//!    by re-solving without each of its edges (every other matching misses one);
//! 3. if the optimum is not unique by the margin (a tie: identical boxes,
//!    symmetric synthetic scenes), SciPy's algorithm runs on the whole dense
//!    matrix, exactly as in TrackEval, so its tie-breaking is reproduced too.
//!
//! SciPy's result is optimal up to rounding (~1e-15 relative), far below the
//! margin, so whenever steps 1-2 succeed it contains exactly the proven pairs.
//! `tests::equals_dense_solve_on_tie_rich_matrices` checks the equality on
//! thousands of random, tie-rich matrices.

use motdetr_geometry::linear_sum_assignment;

use crate::error::MetricsError;

/// Relative margin by which a component's optimum must beat its runner-up to be
/// taken without the dense solve. Far above the rounding of SciPy's dual updates
/// (~1e-15 relative on these 40-row problems), far below any real difference.
const UNIQUE_MARGIN: f64 = 1e-9;

/// A positive entry `(row, col, weight)` of a frame's `[n, m]` score matrix.
pub type Edge = (usize, usize, f64);

/// Reusable buffers, so that a sequence's thousands of frames allocate once.
#[derive(Default)]
pub struct Matcher {
    parent: Vec<usize>,
    /// Per component root, the indices of its edges.
    comp_edges: Vec<Vec<usize>>,
    rows: Vec<usize>,
    cols: Vec<usize>,
    /// `[rows, cols]` weights of the component being solved.
    sub: Vec<f64>,
    /// The component's edges in its own row/column numbering.
    local: Vec<(usize, usize)>,
    order: Vec<usize>,
    row_match: Vec<usize>,
    col_match: Vec<usize>,
    dense: Vec<f64>,
}

impl Matcher {
    /// The positive-score pairs `(row, col)`, sorted by row, that
    /// `linear_sum_assignment(score, maximize=True)` assigns, where `score` is the
    /// `[n, m]` matrix holding `edges` (positive, finite, row-major order, each
    /// entry once) and zeros elsewhere.
    pub fn positive_pairs(
        &mut self,
        edges: &[Edge],
        n: usize,
        m: usize,
        out: &mut Vec<(usize, usize)>,
    ) -> Result<(), MetricsError> {
        out.clear();
        if edges.is_empty() {
            return Ok(());
        }
        // Union-find over rows 0..n and columns n..n+m.
        self.parent.clear();
        self.parent.extend(0..n + m);
        for &(i, j, _) in edges {
            let (a, b) = (find(&mut self.parent, i), find(&mut self.parent, n + j));
            if a != b {
                self.parent[a] = b;
            }
        }
        // Group edges by component root (edges stay in row-major order).
        if self.comp_edges.len() < n + m {
            self.comp_edges.resize_with(n + m, Vec::new);
        }
        for (e, &(i, _, _)) in edges.iter().enumerate() {
            let r = find(&mut self.parent, i);
            self.comp_edges[r].push(e);
        }
        let mut unique = true;
        for root in 0..n + m {
            if self.comp_edges[root].is_empty() {
                continue;
            }
            let comp = std::mem::take(&mut self.comp_edges[root]);
            if unique {
                if comp.len() == 1 {
                    let (i, j, _) = edges[comp[0]];
                    out.push((i, j));
                } else {
                    unique = self.solve_component(edges, &comp, out)?;
                }
            }
            // Hand the (cleared) buffer back for the next frame.
            let mut comp = comp;
            comp.clear();
            self.comp_edges[root] = comp;
        }
        if !unique {
            // A tie: reproduce SciPy on the dense matrix, as TrackEval does.
            out.clear();
            self.dense.clear();
            self.dense.resize(n * m, 0.0);
            for &(i, j, w) in edges {
                self.dense[i * m + j] = w;
            }
            for (i, j) in linear_sum_assignment(&self.dense, n, m, true)? {
                if self.dense[i * m + j] > 0.0 {
                    out.push((i, j));
                }
            }
            return Ok(());
        }
        // Rows are unique in a matching: order by row without a general sort.
        if out.len() > 1 {
            self.row_match.clear();
            self.row_match.resize(n, usize::MAX);
            for &(i, j) in out.iter() {
                self.row_match[i] = j;
            }
            out.clear();
            out.extend(
                self.row_match
                    .iter()
                    .enumerate()
                    .filter(|&(_, &j)| j != usize::MAX)
                    .map(|(i, &j)| (i, j)),
            );
        }
        Ok(())
    }

    /// Solves one component; pushes its pairs and returns `true` when its optimum
    /// is proven unique by the margin (otherwise pushes nothing, returns `false`).
    fn solve_component(
        &mut self,
        edges: &[Edge],
        comp: &[usize],
        out: &mut Vec<(usize, usize)>,
    ) -> Result<bool, MetricsError> {
        self.rows.clear();
        self.cols.clear();
        for &e in comp {
            self.rows.push(edges[e].0);
            self.cols.push(edges[e].1);
        }
        // Edges come in row-major order, so rows are already sorted.
        self.rows.dedup();
        insertion_sort(&mut self.cols);
        self.cols.dedup();
        let (r, c) = (self.rows.len(), self.cols.len());
        // Component edges in local coordinates, and its dense weights.
        self.sub.clear();
        self.sub.resize(r * c, 0.0);
        self.local.clear();
        for &e in comp {
            let (i, j, w) = edges[e];
            let a = self.rows.binary_search(&i).expect("row of the component");
            let b = self
                .cols
                .binary_search(&j)
                .expect("column of the component");
            self.local.push((a, b));
            self.sub[a * c + b] = w;
        }
        // 1. Greedy matching, heaviest edge first (ties: row-major order).
        let sub = &self.sub;
        self.order.clear();
        self.order.extend(0..self.local.len());
        let local = &self.local;
        // Heaviest first, stable (ties keep row-major order); components are small.
        let weight = |e: usize| sub[local[e].0 * c + local[e].1];
        for k in 1..self.order.len() {
            let mut q = k;
            while q > 0 && weight(self.order[q - 1]) < weight(self.order[q]) {
                self.order.swap(q - 1, q);
                q -= 1;
            }
        }
        self.row_match.clear();
        self.row_match.resize(r, usize::MAX);
        self.col_match.clear();
        self.col_match.resize(c, usize::MAX);
        let mut greedy = Vec::with_capacity(r.min(c));
        for &e in &self.order {
            let (a, b) = local[e];
            if self.row_match[a] == usize::MAX && self.col_match[b] == usize::MAX {
                self.row_match[a] = b;
                self.col_match[b] = a;
                greedy.push((a, b));
            }
        }
        if self.certified(&greedy, r, c) {
            out.extend(greedy.iter().map(|&(a, b)| (self.rows[a], self.cols[b])));
            return Ok(true);
        }

        // 2. The exact optimum of the component, proven unique by re-solving.
        let best = positive_solution(&self.sub, r, c)?;
        let best_total: f64 = best.iter().map(|&(a, b)| self.sub[a * c + b]).sum();
        if !self.certified(&best, r, c) {
            for &(a, b) in &best {
                let saved = self.sub[a * c + b];
                self.sub[a * c + b] = 0.0;
                let alt = positive_solution(&self.sub, r, c)?;
                let alt_total: f64 = alt.iter().map(|&(x, y)| self.sub[x * c + y]).sum();
                self.sub[a * c + b] = saved;
                if best_total - alt_total <= UNIQUE_MARGIN * best_total.abs().max(1.0) {
                    return Ok(false);
                }
            }
        }
        out.extend(best.iter().map(|&(a, b)| (self.rows[a], self.cols[b])));
        Ok(true)
    }

    /// Whether `matching` (local coordinates) is provably the unique optimum of the
    /// component in `self.sub` by the margin: a dual solution with strictly
    /// positive reduced cost on every edge outside the matching and on every
    /// matched vertex (strict complementary slackness). Tries a few splits of each
    /// matched edge's weight between its two ends.
    fn certified(&mut self, matching: &[(usize, usize)], r: usize, c: usize) -> bool {
        let scale = matching
            .iter()
            .map(|&(a, b)| self.sub[a * c + b])
            .fold(0.0, f64::max);
        let delta = UNIQUE_MARGIN * scale.max(1.0);
        self.row_match.clear();
        self.row_match.resize(r, usize::MAX);
        self.col_match.clear();
        self.col_match.resize(c, usize::MAX);
        for &(a, b) in matching {
            self.row_match[a] = b;
            self.col_match[b] = a;
        }
        'split: for lambda in [0.5, 0.8, 0.2, 0.95, 0.05] {
            let u = |a: usize| match self.row_match[a] {
                usize::MAX => 0.0,
                b => lambda * self.sub[a * c + b],
            };
            let v = |b: usize| match self.col_match[b] {
                usize::MAX => 0.0,
                a => (1.0 - lambda) * self.sub[a * c + b],
            };
            for &(a, b) in matching {
                if u(a) <= delta || v(b) <= delta {
                    continue 'split;
                }
            }
            for &(a, b) in &self.local {
                if self.row_match[a] != b && u(a) + v(b) - self.sub[a * c + b] <= delta {
                    continue 'split;
                }
            }
            return true;
        }
        false
    }
}

/// Sorts a short slice (the columns of one component) without the general sort's
/// set-up cost.
fn insertion_sort(v: &mut [usize]) {
    for k in 1..v.len() {
        let mut q = k;
        while q > 0 && v[q - 1] > v[q] {
            v.swap(q - 1, q);
            q -= 1;
        }
    }
}

/// Positive pairs of SciPy's maximising assignment of a small dense matrix.
fn positive_solution(w: &[f64], r: usize, c: usize) -> Result<Vec<(usize, usize)>, MetricsError> {
    Ok(linear_sum_assignment(w, r, c, true)?
        .into_iter()
        .filter(|&(a, b)| w[a * c + b] > 0.0)
        .collect())
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn dense(w: &[f64], n: usize, m: usize) -> Vec<(usize, usize)> {
        linear_sum_assignment(w, n, m, true)
            .unwrap()
            .into_iter()
            .filter(|&(i, j)| w[i * m + j] > 0.0)
            .collect()
    }

    fn edges_of(w: &[f64], m: usize) -> Vec<Edge> {
        w.iter()
            .enumerate()
            .filter(|(_, v)| **v > 0.0)
            .map(|(k, &v)| (k / m, k % m, v))
            .collect()
    }

    #[test]
    fn equals_dense_solve_on_tie_rich_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut matcher = Matcher::default();
        let mut out = Vec::new();
        for trial in 0..6000 {
            let n = rng.random_range(0..12);
            let m = rng.random_range(0..12);
            let density = rng.random::<f64>() * 0.6;
            let w: Vec<f64> = (0..n * m)
                .map(|k| {
                    let diagonal = k / m.max(1) == k % m.max(1);
                    if trial % 3 == 2 && diagonal {
                        // Tracking-like: a strong own match per row ...
                        0.5 + 0.5 * rng.random::<f64>()
                    } else if rng.random::<f64>() > density {
                        0.0
                    } else if trial % 3 == 0 {
                        // Few distinct values: exact ties everywhere.
                        rng.random_range(1..4) as f64 * 0.25
                    } else if trial % 3 == 1 {
                        rng.random::<f64>()
                            + if rng.random::<f64>() < 0.3 {
                                1000.0
                            } else {
                                0.0
                            }
                    } else {
                        // ... and weak cross overlaps.
                        0.3 * rng.random::<f64>()
                    }
                })
                .collect();
            matcher
                .positive_pairs(&edges_of(&w, m), n, m, &mut out)
                .unwrap();
            assert_eq!(out, dense(&w, n, m), "trial {trial}: {n}x{m} {w:?}");
        }
    }

    #[test]
    fn disjoint_pairs_need_no_solve() {
        let w = [0.0, 0.7, 0.0, 0.0, 0.0, 0.0, 0.9, 0.0, 0.0];
        let mut out = Vec::new();
        Matcher::default()
            .positive_pairs(&edges_of(&w, 3), 3, 3, &mut out)
            .unwrap();
        assert_eq!(out, vec![(0, 1), (2, 0)]);
    }
}

//! Short open paths through a set of camera positions: Real-Sort's ordering.
//!
//! The paper sorts 100 random viewpoints "with the objective of minimizing frame-to-frame
//! distance" and does not publish how. We build an open path (no return to the start):
//! nearest neighbour from every possible start, keep the shortest, then 2-opt (reverse a
//! segment whenever that shortens the path, first improvement, until none does). Both
//! steps are deterministic; 2-opt only accepts strict improvements, so it never lengthens
//! the nearest-neighbour path. Cost: O(n³) for the starts plus O(n²) per 2-opt sweep,
//! milliseconds for n = 100.

/// A symmetric distance matrix, row-major `n x n`.
#[derive(Debug, Clone)]
pub struct DistanceMatrix {
    n: usize,
    d: Vec<f64>,
}

impl DistanceMatrix {
    /// Euclidean distances between `points`.
    pub fn euclidean(points: &[[f64; 3]]) -> Self {
        let n = points.len();
        let mut d = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let (a, b) = (points[i], points[j]);
                d[i * n + j] =
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            }
        }
        Self { n, d }
    }
    pub fn len(&self) -> usize {
        self.n
    }
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.d[i * self.n + j]
    }
}

/// Sum of consecutive distances along `order`.
pub fn path_length(order: &[usize], d: &DistanceMatrix) -> f64 {
    order.windows(2).map(|w| d.get(w[0], w[1])).sum()
}

/// Greedy path from `start`: always go to the nearest unvisited node (lowest index on ties).
pub fn nearest_neighbour_path(d: &DistanceMatrix, start: usize) -> Vec<usize> {
    let n = d.len();
    if n == 0 {
        return vec![];
    }
    let mut visited = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut cur = start;
    visited[cur] = true;
    order.push(cur);
    for _ in 1..n {
        let mut best = usize::MAX;
        let mut best_d = f64::INFINITY;
        for (j, seen) in visited.iter().enumerate() {
            if !seen && (d.get(cur, j) < best_d || best == usize::MAX) {
                best = j;
                best_d = d.get(cur, j);
            }
        }
        visited[best] = true;
        order.push(best);
        cur = best;
    }
    order
}

/// The shortest of the nearest-neighbour paths over all starts (first start on ties).
pub fn best_nearest_neighbour_path(d: &DistanceMatrix) -> Vec<usize> {
    let mut best: Vec<usize> = vec![];
    let mut best_len = f64::INFINITY;
    for s in 0..d.len() {
        let p = nearest_neighbour_path(d, s);
        let l = path_length(&p, d);
        if l < best_len {
            best_len = l;
            best = p;
        }
    }
    best
}

/// Improves an open path by segment reversals until no reversal shortens it by more than
/// `1e-12` (relative to the path length). Reversing `order[i..=j]` changes the length by
/// `d(o[i-1], o[j]) + d(o[i], o[j+1]) - d(o[i-1], o[i]) - d(o[j], o[j+1])`, where a term
/// with an index outside the path is 0 (an open path may reverse its ends).
pub fn two_opt(mut order: Vec<usize>, d: &DistanceMatrix) -> Vec<usize> {
    let n = order.len();
    if n < 3 {
        return order;
    }
    let eps = 1e-12 * path_length(&order, d).max(1e-300);
    loop {
        let mut improved = false;
        for i in 0..n - 1 {
            for j in i + 1..n {
                if i == 0 && j == n - 1 {
                    continue; // reversing the whole path changes nothing
                }
                let before_i = if i > 0 { Some(order[i - 1]) } else { None };
                let after_j = if j + 1 < n { Some(order[j + 1]) } else { None };
                let (a, b) = (order[i], order[j]);
                let old =
                    before_i.map_or(0.0, |p| d.get(p, a)) + after_j.map_or(0.0, |q| d.get(b, q));
                let new =
                    before_i.map_or(0.0, |p| d.get(p, b)) + after_j.map_or(0.0, |q| d.get(a, q));
                if new < old - eps {
                    order[i..=j].reverse();
                    improved = true;
                }
            }
        }
        if !improved {
            return order;
        }
    }
}

/// Real-Sort's order of `points`: best nearest-neighbour path, then 2-opt.
pub fn short_path_order(points: &[[f64; 3]]) -> Vec<usize> {
    let d = DistanceMatrix::euclidean(points);
    two_opt(best_nearest_neighbour_path(&d), &d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_points(seed: u64, n: usize) -> Vec<[f64; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                [
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                    0.2 * rng.random::<f64>(),
                ]
            })
            .collect()
    }

    fn is_permutation(p: &[usize], n: usize) -> bool {
        let mut s = p.to_vec();
        s.sort();
        s == (0..n).collect::<Vec<_>>()
    }

    #[test]
    fn two_opt_never_lengthens_and_beats_nn_on_random_points() {
        let mut strictly_better = 0;
        for seed in 0..30 {
            let n = 5 + (seed as usize * 7) % 96;
            let pts = random_points(seed, n);
            let d = DistanceMatrix::euclidean(&pts);
            for start in [0, n / 2] {
                let nn = nearest_neighbour_path(&d, start);
                assert!(is_permutation(&nn, n));
                let opt = two_opt(nn.clone(), &d);
                assert!(is_permutation(&opt, n));
                assert!(path_length(&opt, &d) <= path_length(&nn, &d) + 1e-12);
            }
            let best = best_nearest_neighbour_path(&d);
            let opt = two_opt(best.clone(), &d);
            if path_length(&opt, &d) < path_length(&best, &d) - 1e-9 {
                strictly_better += 1;
            }
        }
        // The 100-point case specifically.
        let pts = random_points(12345, 100);
        let d = DistanceMatrix::euclidean(&pts);
        let nn = best_nearest_neighbour_path(&d);
        let opt = two_opt(nn.clone(), &d);
        assert!(
            path_length(&opt, &d) < 0.99 * path_length(&nn, &d),
            "{} vs {}",
            path_length(&opt, &d),
            path_length(&nn, &d)
        );
        assert!(strictly_better >= 10, "{strictly_better}");
    }

    #[test]
    fn collinear_points_are_sorted() {
        let xs = [0.5, 0.1, 0.9, 0.3, 0.7, 0.0, 1.0];
        let pts: Vec<[f64; 3]> = xs.iter().map(|&x| [x, 0.0, 0.0]).collect();
        let order = short_path_order(&pts);
        let d = DistanceMatrix::euclidean(&pts);
        assert!((path_length(&order, &d) - 1.0).abs() < 1e-12);
        assert!(short_path_order(&[]).is_empty());
        assert_eq!(short_path_order(&[[1.0, 2.0, 3.0]]), vec![0]);
    }
}

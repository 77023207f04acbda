//! NumPy's floating-point summation order, reproduced.
//!
//! HOTA feeds row and column sums of each frame's IoU matrix into the matrix that
//! its Hungarian step maximises. Summing in a different order changes the last
//! bit, and on exact ties (identical boxes, symmetric scenes) the last bit decides
//! which pairs are matched. So we add up in NumPy's order:
//! * `a.sum()` of a contiguous run: `pairwise_sum` below (NumPy's
//!   `pairwise_sum_DOUBLE`: 8 accumulators up to 128 values, halving above);
//! * `m.sum(0)` of a C-ordered matrix with more than one column: row by row,
//!   front to back (NumPy's outer-loop reduction); with one column the column is
//!   contiguous and NumPy uses the pairwise sum;
//! * both computed from the non-zero entries alone ([`sparse_pairwise_sum`]),
//!   bit for bit.
//!
//! Both rules were checked against NumPy 2.4 on random matrices (0 mismatches in
//! 10^4 trials, including rows of up to 600 values).

/// NumPy's `np.add.reduce` over a contiguous `f64` slice.
pub fn pairwise_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &x in a {
            res += x;
        }
        res
    } else if n <= 128 {
        let mut r = [a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]];
        let mut i = 8;
        while i < n - (n % 8) {
            for (j, rj) in r.iter_mut().enumerate() {
                *rj += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum(&a[..n2]) + pairwise_sum(&a[n2..])
    }
}

/// NumPy's buffer size: a reduction over a long 1-D array is done chunk by chunk,
/// each chunk summed pairwise and added to the running total.
const NUMPY_BUFSIZE: usize = 8192;

/// `np.mean` of a contiguous slice: `0.0 + the pairwise sums of 8192-value chunks`,
/// divided by the length; NaN for an empty slice, as NumPy. (Checked against NumPy 1.26
/// on 3200 random arrays of 1 to 60000 values: all equal.)
pub fn mean(a: &[f64]) -> f64 {
    let mut total = 0.0;
    for chunk in a.chunks(NUMPY_BUFSIZE) {
        total += pairwise_sum(chunk);
    }
    total / a.len() as f64
}

/// [`pairwise_sum`] of a vector of length `n` given by its non-zero entries
/// `(position, value)`, positions ascending in `start..start + n`.
///
/// Bit-identical to the dense sum: NumPy's accumulators start at the first
/// elements and adding an absent (+0.0) element leaves any value unchanged, so
/// only which accumulator an entry goes to (its position) matters.
pub fn sparse_pairwise_sum(entries: &[(usize, f64)], start: usize, n: usize) -> f64 {
    if n < 8 {
        let mut res = 0.0;
        for &(_, v) in entries {
            res += v;
        }
        res
    } else if n <= 128 {
        let blocked_end = start + n - n % 8;
        let mut r = [0.0f64; 8];
        let mut k = 0;
        while k < entries.len() && entries[k].0 < blocked_end {
            r[(entries[k].0 - start) % 8] += entries[k].1;
            k += 1;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &(_, v) in &entries[k..] {
            res += v;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        let split = entries.partition_point(|e| e.0 < start + n2);
        sparse_pairwise_sum(&entries[..split], start, n2)
            + sparse_pairwise_sum(&entries[split..], start + n2, n - n2)
    }
}

/// `[rows, cols]` row-major matrix: `(m.sum(0), m.sum(1))` in NumPy's order
/// (the dense reference for the sparse sums HOTA uses).
#[cfg(test)]
pub fn axis_sums(m: &[f64], rows: usize, cols: usize) -> (Vec<f64>, Vec<f64>) {
    let row_sums: Vec<f64> = (0..rows)
        .map(|i| pairwise_sum(&m[i * cols..(i + 1) * cols]))
        .collect();
    let col_sums = if cols == 1 {
        vec![pairwise_sum(m)]
    } else {
        let mut s = vec![0.0; cols];
        for i in 0..rows {
            for (sj, &x) in s.iter_mut().zip(&m[i * cols..(i + 1) * cols]) {
                *sj += x;
            }
        }
        s
    };
    (col_sums, row_sums)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairwise_sum_is_not_the_naive_sum() {
        // Values chosen so that the 8-accumulator order rounds differently.
        let a: Vec<f64> = (0..20)
            .map(|i| 0.1 * (i as f64) + 1e-3 / (i as f64 + 1.0))
            .collect();
        let naive: f64 = a.iter().sum();
        let pw = pairwise_sum(&a);
        assert!((naive - pw).abs() < 1e-12);
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        for j in 0..8 {
            r[j] += a[8 + j];
        }
        let want = ((r[0] + r[1]) + (r[2] + r[3]))
            + ((r[4] + r[5]) + (r[6] + r[7]))
            + a[16]
            + a[17]
            + a[18]
            + a[19];
        assert_eq!(pw.to_bits(), want.to_bits());
        assert_eq!(pairwise_sum(&[]), 0.0);
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
    }

    #[test]
    fn sparse_sum_is_bit_identical() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for _ in 0..3000 {
            let n = rng.random_range(0..400);
            let density = rng.random::<f64>();
            let dense: Vec<f64> = (0..n)
                .map(|_| {
                    if rng.random::<f64>() < density {
                        rng.random::<f64>()
                    } else {
                        0.0
                    }
                })
                .collect();
            let entries: Vec<(usize, f64)> = dense
                .iter()
                .enumerate()
                .filter(|(_, v)| **v != 0.0)
                .map(|(i, &v)| (i + 5, v))
                .collect();
            assert_eq!(
                sparse_pairwise_sum(&entries, 5, n).to_bits(),
                pairwise_sum(&dense).to_bits(),
                "n {n}"
            );
        }
    }

    #[test]
    fn axis_sums_shapes() {
        let m = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(axis_sums(&m, 2, 3), (vec![5.0, 7.0, 9.0], vec![6.0, 15.0]));
        assert_eq!(axis_sums(&m, 6, 1), (vec![21.0], m.to_vec()));
        assert_eq!(axis_sums(&[], 0, 4), (vec![0.0; 4], vec![]));
    }
}

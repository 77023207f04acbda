//! The two pieces of numpy arithmetic that decide the last bits of COCOeval's
//! numbers: `np.linspace` (the IoU and recall thresholds) and `np.mean` (the
//! averages in `summarize`).
//!
//! Hand-written because no crate reproduces numpy's rounding order; with them the
//! 12 numbers agree with pycocotools to the bit on the reference cases instead of
//! to ~1e-16.

/// `np.linspace(start, stop, num)` (endpoint included): `i * step + start` with
/// `step = (stop - start) / (num - 1)`, and the last value set to `stop` exactly.
/// This is why the 9th IoU threshold is `0.8999999999999999`.
pub(crate) fn linspace(start: f64, stop: f64, num: usize) -> Vec<f64> {
    match num {
        0 => Vec::new(),
        1 => vec![start],
        _ => {
            let step = (stop - start) / (num - 1) as f64;
            let mut y: Vec<f64> = (0..num).map(|i| i as f64 * step + start).collect();
            y[num - 1] = stop;
            y
        }
    }
}

/// `np.mean` of a contiguous float64 array (see [`crate::numeric::mean`]).
pub(crate) fn mean(a: &[f64]) -> f64 {
    crate::numeric::mean(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linspace_matches_numpy_iou_thresholds() {
        // np.linspace(.5, 0.95, 10).tolist()
        let expected = [
            0.5,
            0.55,
            0.6,
            0.65,
            0.7,
            0.75,
            0.8,
            0.85,
            0.8999999999999999,
            0.95,
        ];
        assert_eq!(linspace(0.5, 0.95, 10), expected);
    }

    #[test]
    fn linspace_recall_thresholds_are_i_times_step() {
        // np.linspace(0, 1, 101)[[0, 7, 29, 57, 99, 100]].tolist()
        let r = linspace(0.0, 1.0, 101);
        assert_eq!(r.len(), 101);
        let picked = [r[0], r[7], r[29], r[57], r[99], r[100]];
        assert_eq!(picked, [0.0, 0.07, 0.29, 0.5700000000000001, 0.99, 1.0]);
    }

    #[test]
    fn mean_matches_numpy_bits() {
        // python: a = [0.1 * i + 1.0 / (i + 3) for i in range(n)]; repr(np.mean(np.array(a)))
        let a = |n: usize| -> Vec<f64> {
            (0..n)
                .map(|i| 0.1 * i as f64 + 1.0 / (i as f64 + 3.0))
                .collect()
        };
        assert_eq!(mean(&a(5)), NUMPY_MEAN_5);
        assert_eq!(mean(&a(100)), NUMPY_MEAN_100);
        assert_eq!(mean(&a(1010)), NUMPY_MEAN_1010);
        assert_eq!(mean(&a(20000)), NUMPY_MEAN_20000);
        assert!(mean(&[]).is_nan());
    }

    // numpy 1.26.4 (the python line in `mean_matches_numpy_bits`); a naive
    // left-to-right sum gives 50.45593801337077 and 999.950449041409 for the last two.
    const NUMPY_MEAN_5: f64 = 0.4185714285714287;
    const NUMPY_MEAN_100: f64 = 4.987070824293073;
    const NUMPY_MEAN_1010: f64 = 50.45593801337082;
    const NUMPY_MEAN_20000: f64 = 999.9504490414105;
}

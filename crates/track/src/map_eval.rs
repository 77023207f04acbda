//! How good a 3D map is: localisation and count error against the true object
//! centres (beyond the paper, which scores 2D tracks only).
//!
//! Estimated and true centres are matched one-to-one by Hungarian assignment on
//! Euclidean distance, pairs farther apart than `radius` forbidden. Matched pairs
//! give the localisation error; unmatched estimates are spurious objects
//! (duplicates or false positives), unmatched true objects are missed.

use crate::association::FORBIDDEN;
use motdetr_geometry::{AssignmentError, linear_sum_assignment};
use nalgebra::Vector3;
use serde::Serialize;
use thiserror::Error;

/// Map quality numbers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapEvaluation {
    pub estimated: usize,
    pub truth: usize,
    pub matched: usize,
    /// Estimated objects matched to no true object.
    pub spurious: usize,
    /// True objects matched to no estimate.
    pub missed: usize,
    /// `estimated - truth`: what a fruit counter gets wrong.
    pub count_error: i64,
    /// Localisation error of the matched pairs, metres (NaN when none matched).
    pub mean_error: f64,
    pub rmse: f64,
    pub median_error: f64,
    pub max_error: f64,
}

/// Why a map could not be evaluated.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MapEvalError {
    #[error("match radius {0} must be finite and > 0")]
    Radius(f64),
    #[error("{which} position {index} is not finite")]
    NonFinite { which: &'static str, index: usize },
    #[error(transparent)]
    Assignment(#[from] AssignmentError),
}

/// Scores `estimated` object centres against `truth` centres (metres).
pub fn evaluate_map(
    estimated: &[Vector3<f64>],
    truth: &[Vector3<f64>],
    radius: f64,
) -> Result<MapEvaluation, MapEvalError> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(MapEvalError::Radius(radius));
    }
    for (which, set) in [("estimated", estimated), ("true", truth)] {
        if let Some(index) = set.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(MapEvalError::NonFinite { which, index });
        }
    }
    let (ne, nt) = (estimated.len(), truth.len());
    let mut cost = Vec::with_capacity(ne * nt);
    for e in estimated {
        cost.extend(truth.iter().map(|t| {
            let d = (e - t).norm();
            if d <= radius { d } else { FORBIDDEN }
        }));
    }
    let mut errors: Vec<f64> = linear_sum_assignment(&cost, ne, nt, false)?
        .into_iter()
        .map(|(i, j)| cost[i * nt + j])
        .filter(|&d| d < FORBIDDEN)
        .collect();
    errors.sort_by(|a, b| a.total_cmp(b));
    let matched = errors.len();
    let (mean_error, rmse, median_error, max_error) = if matched == 0 {
        (f64::NAN, f64::NAN, f64::NAN, f64::NAN)
    } else {
        let m = matched as f64;
        let median = if matched % 2 == 1 {
            errors[matched / 2]
        } else {
            0.5 * (errors[matched / 2 - 1] + errors[matched / 2])
        };
        (
            errors.iter().sum::<f64>() / m,
            (errors.iter().map(|e| e * e).sum::<f64>() / m).sqrt(),
            median,
            errors[matched - 1],
        )
    };
    Ok(MapEvaluation {
        estimated: ne,
        truth: nt,
        matched,
        spurious: ne - matched,
        missed: nt - matched,
        count_error: ne as i64 - nt as i64,
        mean_error,
        rmse,
        median_error,
        max_error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_example() {
        let truth = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(5.0, 0.0, 0.0),
        ];
        let est = [
            Vector3::new(0.03, 0.0, 0.0),
            Vector3::new(0.99, 0.0, 0.0),
            Vector3::new(1.02, 0.0, 0.0), // duplicate of the second object
            Vector3::new(9.0, 0.0, 0.0),  // nowhere near
        ];
        let r = evaluate_map(&est, &truth, 0.1).unwrap();
        assert_eq!(
            (r.matched, r.spurious, r.missed, r.count_error),
            (2, 2, 1, 1)
        );
        assert!((r.mean_error - 0.02).abs() < 1e-12);
        assert!((r.max_error - 0.03).abs() < 1e-12);
        assert!((r.median_error - 0.02).abs() < 1e-12);
    }

    #[test]
    fn empty_and_bad() {
        let r = evaluate_map(&[], &[Vector3::zeros()], 0.1).unwrap();
        assert_eq!((r.matched, r.missed, r.count_error), (0, 1, -1));
        assert!(r.mean_error.is_nan());
        assert!(evaluate_map(&[], &[], 0.0).is_err());
        assert!(matches!(
            evaluate_map(&[Vector3::new(f64::NAN, 0.0, 0.0)], &[], 1.0),
            Err(MapEvalError::NonFinite {
                which: "estimated",
                index: 0
            })
        ));
    }
}

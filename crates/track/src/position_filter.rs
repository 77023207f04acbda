//! The per-object 3D Kalman filter: constant position in a static scene.
//!
//! State `x` = the object's 3D centre (metres), `F = H = I`; the reference code's
//! numbers are `P0 = R = 0.01 I`, `Q = 0.001 I`, predicted every frame. With
//! `F = H = I` the predict step only inflates the covariance, so an object unseen
//! for `k` frames has `P + k Q` and a proportionally wider Mahalanobis gate.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Noise levels of [`PositionFilter`], as variances in m^2 on each axis (isotropic).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PositionFilterParams {
    /// `P0 = initial_variance * I`.
    pub initial_variance: f64,
    /// `R = measurement_variance * I`.
    pub measurement_variance: f64,
    /// `Q = process_variance * I`, added at every predict.
    pub process_variance: f64,
}

impl Default for PositionFilterParams {
    /// The reference implementation's values.
    fn default() -> Self {
        Self {
            initial_variance: 0.01,
            measurement_variance: 0.01,
            process_variance: 0.001,
        }
    }
}

/// Mean and covariance of one object's 3D position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionFilter {
    pub mean: Vector3<f64>,
    pub covariance: Matrix3<f64>,
}

impl PositionFilter {
    /// A filter at the first measurement, with `P0`.
    pub fn new(measurement: Vector3<f64>, params: &PositionFilterParams) -> Self {
        Self {
            mean: measurement,
            covariance: Matrix3::identity() * params.initial_variance,
        }
    }

    /// `P <- F P F^T + Q` with `F = I`.
    pub fn predict(&mut self, params: &PositionFilterParams) {
        self.covariance += Matrix3::identity() * params.process_variance;
    }

    /// Innovation covariance `S = H P H^T + R = P + R`, inverted. `S` is a sum of
    /// positive definite matrices, so the inverse exists; the `None` branch only
    /// guards against covariances corrupted to non-finite values.
    pub fn innovation_inverse(&self, params: &PositionFilterParams) -> Option<Matrix3<f64>> {
        let s = self.covariance + Matrix3::identity() * params.measurement_variance;
        s.cholesky().map(|c| c.inverse())
    }

    /// Squared Mahalanobis distance `y^T S^-1 y`, `y = z - x`, given `S^-1`
    /// (compute it once per track with [`Self::innovation_inverse`]).
    #[inline]
    pub fn mahalanobis_sq_with(&self, s_inv: &Matrix3<f64>, measurement: &Vector3<f64>) -> f64 {
        let y = measurement - self.mean;
        y.dot(&(s_inv * y))
    }

    /// Squared Mahalanobis distance of a measurement (convenience; see
    /// [`Self::mahalanobis_sq_with`] for the hot path).
    pub fn mahalanobis_sq(&self, measurement: &Vector3<f64>, params: &PositionFilterParams) -> f64 {
        match self.innovation_inverse(params) {
            Some(s_inv) => self.mahalanobis_sq_with(&s_inv, measurement),
            None => f64::INFINITY,
        }
    }

    /// Kalman update with a measured position. Joseph form, which keeps `P`
    /// symmetric positive definite over the 100,000-frame runs we soak-test.
    pub fn update(&mut self, measurement: &Vector3<f64>, params: &PositionFilterParams) {
        let r = Matrix3::identity() * params.measurement_variance;
        let s = self.covariance + r;
        let Some(s_inv) = s.cholesky().map(|c| c.inverse()) else {
            return;
        };
        let k = self.covariance * s_inv;
        self.mean += k * (measurement - self.mean);
        let i_k = Matrix3::identity() - k;
        self.covariance = i_k * self.covariance * i_k.transpose() + k * r * k.transpose();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_kalman_hand_values() {
        let p = PositionFilterParams::default();
        let mut f = PositionFilter::new(Vector3::new(0.0, 0.0, 0.0), &p);
        f.predict(&p); // P = 0.011
        assert!((f.covariance[(0, 0)] - 0.011).abs() < 1e-15);
        // S = 0.021, d^2 = 3 * 0.1^2 / 0.021 for a 0.1 m step on each axis.
        let z = Vector3::new(0.1, 0.1, 0.1);
        assert!((f.mahalanobis_sq(&z, &p) - 0.03 / 0.021).abs() < 1e-12);
        f.update(&z, &p);
        let k = 0.011 / 0.021;
        assert!((f.mean[0] - 0.1 * k).abs() < 1e-12);
        assert!((f.covariance[(0, 0)] - (1.0 - k) * 0.011).abs() < 1e-12);
        assert_eq!(f.covariance[(0, 1)], 0.0);
    }

    #[test]
    fn repeated_updates_converge_to_steady_state() {
        // Steady state of P+ for F = H = I: P^2 + Q P - Q R = 0.
        let p = PositionFilterParams::default();
        let mut f = PositionFilter::new(Vector3::zeros(), &p);
        for _ in 0..200 {
            f.predict(&p);
            f.update(&Vector3::zeros(), &p);
        }
        let (q, r) = (p.process_variance, p.measurement_variance);
        let steady = (-q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
        assert!((f.covariance[(2, 2)] - steady).abs() < 1e-12);
    }
}

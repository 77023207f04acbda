//! FairMOT's (and DeepSORT's) constant-velocity Kalman filter on a box.
//!
//! State `[cx, cy, a, h, vx, vy, va, vh]`: box centre, aspect ratio `a = w / h`,
//! height, and their velocities; the measurement is `[cx, cy, a, h]`. The noise is
//! not fixed but scaled by the box height, so a near (large) object is allowed to
//! move more pixels than a far one: position standard deviations are
//! `h / 20` (`std_weight_position`), velocity ones `h / 160`
//! (`std_weight_velocity`), the aspect ratio gets small fixed ones. Values from
//! FairMOT's `tracking_utils/kalman_filter.py`:
//! * start: std `[2h/20, 2h/20, 1e-2, 2h/20, 10h/160, 10h/160, 1e-5, 10h/160]`;
//! * predict: `Q` std `[h/20, h/20, 1e-2, h/20, h/160, h/160, 1e-5, h/160]`, `h`
//!   the state's height before the step;
//! * measurement: `R` std `[h/20, h/20, 1e-1, h/20]`, `h` the predicted height;
//! * gating: squared Mahalanobis distance of a measurement under `H P H^T + R`,
//!   compared with `chi2inv95[4] = 9.4877`.
//!
//! Kept apart from SORT's [`crate::box_filter::BoxFilter`] on purpose: SORT's state is
//! `[u, v, s, r]` (area and aspect, 7-D, the aspect without velocity) with fixed
//! noise matrices, this one `[cx, cy, a, h]` (8-D) with height-scaled noise. Each
//! tracker's published behaviour depends on its own parameterisation (SORT's area
//! velocity clamp, FairMOT's zeroing of `vh` for lost tracks), so one shared filter
//! would reproduce neither.

use motdetr_geometry::BoxXywh;
use nalgebra::{SMatrix, SVector};

type State = SVector<f64, 8>;
type Cov = SMatrix<f64, 8, 8>;
type Meas = SVector<f64, 4>;
type MeasCov = SMatrix<f64, 4, 4>;

/// FairMOT's `_std_weight_position`.
pub const STD_WEIGHT_POSITION: f64 = 1.0 / 20.0;
/// FairMOT's `_std_weight_velocity`.
pub const STD_WEIGHT_VELOCITY: f64 = 1.0 / 160.0;
/// `chi2inv95[4]`: the 0.95 quantile of chi-square with 4 degrees of freedom, the
/// gate on [`XyahFilter::gating_distance`].
pub const CHI2_4D_95: f64 = 9.4877;

/// `[cx, cy, a, h]` of a box.
pub fn box_to_xyah(b: BoxXywh) -> Meas {
    let (cx, cy) = b.centre();
    Meas::new(cx, cy, b.w / b.h, b.h)
}

/// The box of `[cx, cy, a, h]`; `None` when the aspect or height is not positive
/// and finite (a lost track's extrapolation can collapse it).
pub fn xyah_to_box(m: &[f64]) -> Option<BoxXywh> {
    let (cx, cy, a, h) = (m[0], m[1], m[2], m[3]);
    let w = a * h;
    let b = BoxXywh::new(cx - 0.5 * w, cy - 0.5 * h, w, h);
    (a > 0.0 && h > 0.0 && b.is_valid()).then_some(b)
}

/// One FairMOT track's motion model: mean and covariance of the 8-D state.
#[derive(Debug, Clone, PartialEq)]
pub struct XyahFilter {
    pub mean: State,
    pub covariance: Cov,
}

fn diag_squared(std: [f64; 8]) -> Cov {
    Cov::from_diagonal(&State::from_fn(|i, _| std[i] * std[i]))
}

impl XyahFilter {
    /// `initiate`: the box with zero velocity, the start covariance above.
    pub fn new(b: BoxXywh) -> Self {
        let z = box_to_xyah(b);
        let mut mean = State::zeros();
        mean.fixed_rows_mut::<4>(0).copy_from(&z);
        let (p, v) = (
            2.0 * STD_WEIGHT_POSITION * z[3],
            10.0 * STD_WEIGHT_VELOCITY * z[3],
        );
        Self {
            mean,
            covariance: diag_squared([p, p, 1e-2, p, v, v, 1e-5, v]),
        }
    }

    /// Constant-velocity step, `Q` scaled by the current height.
    pub fn predict(&mut self) {
        let h = self.mean[3];
        let (p, v) = (STD_WEIGHT_POSITION * h, STD_WEIGHT_VELOCITY * h);
        let q = diag_squared([p, p, 1e-2, p, v, v, 1e-5, v]);
        let mut f = Cov::identity();
        for i in 0..4 {
            f[(i, 4 + i)] = 1.0;
        }
        self.mean = f * self.mean;
        self.covariance = f * self.covariance * f.transpose() + q;
    }

    /// `project`: the predicted measurement and its covariance `H P H^T + R`.
    pub fn project(&self) -> (Meas, MeasCov) {
        let h = self.mean[3];
        let p = STD_WEIGHT_POSITION * h;
        let r = MeasCov::from_diagonal(&Meas::new(p * p, p * p, 1e-2, p * p));
        (
            self.mean.fixed_rows::<4>(0).into_owned(),
            self.covariance.fixed_view::<4, 4>(0, 0).into_owned() + r,
        )
    }

    /// Kalman update with a measured box: `K = P H^T S^-1`, `x += K (z - H x)`,
    /// `P -= K S K^T` (FairMOT's form, solved through the Cholesky factor of `S`).
    pub fn update(&mut self, b: BoxXywh) {
        let (projected, s) = self.project();
        let Some(chol) = s.cholesky() else {
            // S >= R > 0 while the filter is finite, so only a corrupted state
            // gets here: restart at the measurement rather than propagate NaN.
            *self = Self::new(b);
            return;
        };
        // P H^T is the first four columns of P; K^T = S^-1 (P H^T)^T.
        let pht: SMatrix<f64, 8, 4> = self.covariance.fixed_view::<8, 4>(0, 0).into_owned();
        let k = chol.solve(&pht.transpose()).transpose();
        let innovation = box_to_xyah(b) - projected;
        self.mean += k * innovation;
        self.covariance -= k * s * k.transpose();
    }

    /// Squared Mahalanobis distance of a box's `[cx, cy, a, h]` from the projected
    /// state (`gating_distance` with `metric='maha'`, all four dimensions).
    /// Infinite when the projected covariance is not positive definite.
    pub fn gating_distance(&self, b: BoxXywh) -> f64 {
        let (projected, s) = self.project();
        let Some(chol) = s.cholesky() else {
            return f64::INFINITY;
        };
        let d = box_to_xyah(b) - projected;
        let z = chol
            .l_dirty()
            .solve_lower_triangular(&d)
            .unwrap_or_else(|| Meas::repeat(f64::INFINITY));
        z.norm_squared()
    }

    /// The current box estimate (FairMOT's `tlwh` of the mean).
    pub fn state_box(&self) -> Option<BoxXywh> {
        xyah_to_box(self.mean.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + b.abs())
    }

    #[test]
    fn conversions_round_trip() {
        let b = BoxXywh::new(10.0, 20.0, 30.0, 15.0);
        let z = box_to_xyah(b);
        assert_eq!(z, Meas::new(25.0, 27.5, 2.0, 15.0));
        let back = xyah_to_box(z.as_slice()).unwrap();
        assert!(close(back.x, b.x) && close(back.y, b.y) && close(back.w, b.w));
        assert!(xyah_to_box(&[0.0, 0.0, 1.0, -1.0]).is_none());
        assert!(xyah_to_box(&[0.0, 0.0, f64::NAN, 1.0]).is_none());
    }

    /// One initiate + predict + update by hand. The eight state entries decouple
    /// into four (position, velocity) pairs because every matrix is block-diagonal
    /// per coordinate, so each pair is a 2-D filter computed on paper.
    #[test]
    fn one_predict_and_update_by_hand() {
        // h = 100: start std 2*100/20 = 10 (var 100) for cx, cy, h; 10*100/160 =
        // 6.25 (var 39.0625) for their velocities; a: 1e-2 (1e-4), va: 1e-5 (1e-10).
        let mut f = XyahFilter::new(BoxXywh::new(0.0, 0.0, 50.0, 100.0));
        assert_eq!(
            f.mean.as_slice(),
            &[25.0, 50.0, 0.5, 100.0, 0.0, 0.0, 0.0, 0.0]
        );
        assert!(close(f.covariance[(0, 0)], 100.0));
        assert!(close(f.covariance[(4, 4)], 39.0625));
        assert!(close(f.covariance[(2, 2)], 1e-4));

        // Predict: Q std h/20 = 5 (var 25), h/160 = 0.625 (var 0.390625).
        // P_xx = 100 + 39.0625 + 25, P_xv = 39.0625, P_vv = 39.0625 + 0.390625.
        f.predict();
        let (pxx, pxv, pvv) = (164.0625, 39.0625, 39.453125);
        assert!(close(f.covariance[(0, 0)], pxx));
        assert!(close(f.covariance[(0, 4)], pxv));
        assert!(close(f.covariance[(4, 4)], pvv));
        // Aspect: 1e-4 + 1e-10 + 1e-4.
        assert!(close(f.covariance[(2, 2)], 2e-4 + 1e-10));

        // Gating distance of a box 10 px to the right: S_xx = P_xx + 25 (R std
        // h/20 = 5), the other coordinates have zero innovation.
        let moved = BoxXywh::new(10.0, 0.0, 50.0, 100.0);
        let s = pxx + 25.0;
        assert!(close(f.gating_distance(moved), 100.0 / s));

        // Update with that box: K_x = P_xx / S, K_v = P_xv / S.
        f.update(moved);
        assert!(close(f.mean[0], 25.0 + 10.0 * pxx / s));
        assert!(close(f.mean[4], 10.0 * pxv / s));
        assert!(close(f.mean[1], 50.0) && close(f.mean[3], 100.0));
        // P -= K S K^T: P_xx - P_xx^2 / S, P_xv - P_xx P_xv / S, P_vv - P_xv^2 / S.
        assert!(close(f.covariance[(0, 0)], pxx - pxx * pxx / s));
        assert!(close(f.covariance[(0, 4)], pxv - pxx * pxv / s));
        assert!(close(f.covariance[(4, 4)], pvv - pxv * pxv / s));
        // Aspect: S_a = 2e-4 + 1e-10 + 1e-2 (R std 1e-1).
        let pa = 2e-4 + 1e-10;
        assert!(close(f.covariance[(2, 2)], pa - pa * pa / (pa + 1e-2)));
    }

    #[test]
    fn learns_constant_velocity_and_gates_far_boxes() {
        let mut f = XyahFilter::new(BoxXywh::new(0.0, 0.0, 30.0, 30.0));
        for k in 1..30 {
            f.predict();
            f.update(BoxXywh::new(3.0 * k as f64, 0.0, 30.0, 30.0));
        }
        assert!((f.mean[4] - 3.0).abs() < 0.1, "vx = {}", f.mean[4]);
        f.predict();
        let b = f.state_box().unwrap();
        assert!((b.x - 90.0).abs() < 0.5, "predicted x = {}", b.x);
        assert!(f.gating_distance(b) < 1e-9);
        assert!(f.gating_distance(BoxXywh::new(400.0, 0.0, 30.0, 30.0)) > CHI2_4D_95);
    }
}

//! SORT's constant-velocity Kalman filter on a box (Bewley et al. 2016).
//!
//! State `[u, v, s, r, du, dv, ds]`: box centre, area (`s`), aspect ratio
//! `r = w / h` (assumed constant, so it has no velocity), and the velocities of
//! the centre and area. The measurement is `[u, v, s, r]`. The noise matrices are
//! the published SORT values: `R = diag(1, 1, 10, 10)`,
//! `P0 = diag(10, 10, 10, 10, 1e4, 1e4, 1e4)` (large velocity uncertainty: the
//! first detection says nothing about motion), `Q = diag(1, 1, 1, 1, 1e-2, 1e-2, 1e-4)`.

use motdetr_geometry::BoxXywh;
use nalgebra::{SMatrix, SVector};

type State = SVector<f64, 7>;
type Cov = SMatrix<f64, 7, 7>;
type Meas = SVector<f64, 4>;

/// `[u, v, s, r]` of a box.
pub fn box_to_measurement(b: BoxXywh) -> Meas {
    let (u, v) = b.centre();
    Meas::new(u, v, b.w * b.h, b.w / b.h)
}

/// The box of a state; `None` when the area or aspect is not positive (the box
/// has collapsed, which the filter can predict).
pub fn state_to_box(x: &State) -> Option<BoxXywh> {
    let (s, r) = (x[2], x[3]);
    let positive_finite = |v: f64| v > 0.0 && v.is_finite();
    if !(positive_finite(s) && positive_finite(r)) {
        return None;
    }
    let w = (s * r).sqrt();
    let h = s / w;
    Some(BoxXywh::new(x[0] - 0.5 * w, x[1] - 0.5 * h, w, h))
}

/// One SORT track's motion model.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxFilter {
    pub x: State,
    pub p: Cov,
}

fn transition() -> Cov {
    let mut f = Cov::identity();
    f[(0, 4)] = 1.0;
    f[(1, 5)] = 1.0;
    f[(2, 6)] = 1.0;
    f
}

fn process_noise() -> Cov {
    Cov::from_diagonal(&State::from_column_slice(&[
        1.0, 1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-4,
    ]))
}

fn measurement_noise() -> SMatrix<f64, 4, 4> {
    SMatrix::<f64, 4, 4>::from_diagonal(&Meas::new(1.0, 1.0, 10.0, 10.0))
}

fn observation() -> SMatrix<f64, 4, 7> {
    SMatrix::<f64, 4, 7>::identity()
}

impl BoxFilter {
    /// Starts at a box with zero velocity.
    pub fn new(b: BoxXywh) -> Self {
        let z = box_to_measurement(b);
        let mut x = State::zeros();
        x.fixed_rows_mut::<4>(0).copy_from(&z);
        let p = Cov::from_diagonal(&State::from_column_slice(&[
            10.0, 10.0, 10.0, 10.0, 1e4, 1e4, 1e4,
        ]));
        Self { x, p }
    }

    /// Constant-velocity predict. As in SORT, an area velocity that would make the
    /// area non-positive is zeroed first.
    pub fn predict(&mut self) {
        if self.x[6] + self.x[2] <= 0.0 {
            self.x[6] = 0.0;
        }
        let f = transition();
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + process_noise();
    }

    /// Kalman update with a measured box (Joseph form, as filterpy's `update`).
    pub fn update(&mut self, b: BoxXywh) {
        let h = observation();
        let r = measurement_noise();
        let z = box_to_measurement(b);
        let s = h * self.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            // S >= R > 0, so this only happens with a corrupted (non-finite) P:
            // restart the filter at the measurement rather than propagate NaN.
            *self = Self::new(b);
            return;
        };
        let k = self.p * h.transpose() * s_inv;
        self.x += k * (z - h * self.x);
        let i_kh = Cov::identity() - k * h;
        self.p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
    }

    /// The current box estimate.
    pub fn state_box(&self) -> Option<BoxXywh> {
        state_to_box(&self.x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_trip() {
        let b = BoxXywh::new(10.0, 20.0, 30.0, 15.0);
        let z = box_to_measurement(b);
        assert_eq!(z, Meas::new(25.0, 27.5, 450.0, 2.0));
        let mut x = State::zeros();
        x.fixed_rows_mut::<4>(0).copy_from(&z);
        let back = state_to_box(&x).unwrap();
        assert!((back.x - b.x).abs() < 1e-12 && (back.h - b.h).abs() < 1e-12);
        x[2] = -1.0;
        assert!(state_to_box(&x).is_none());
    }

    #[test]
    fn learns_constant_velocity() {
        let mut f = BoxFilter::new(BoxXywh::new(0.0, 0.0, 10.0, 10.0));
        for k in 1..30 {
            f.predict();
            f.update(BoxXywh::new(3.0 * k as f64, 0.0, 10.0, 10.0));
        }
        assert!((f.x[4] - 3.0).abs() < 0.1, "du = {}", f.x[4]);
        f.predict();
        let b = f.state_box().unwrap();
        assert!((b.x - 90.0).abs() < 0.5, "predicted x = {}", b.x);
    }

    #[test]
    fn first_update_hand_value() {
        // After one predict from P0, P[0,0] = 10 + 1e4 + 1 (velocity variance
        // flows into position) and the gain on u is P / (P + 1).
        let mut f = BoxFilter::new(BoxXywh::new(0.0, 0.0, 10.0, 10.0));
        f.predict();
        assert!((f.p[(0, 0)] - 10011.0).abs() < 1e-9);
        f.update(BoxXywh::new(1.0, 0.0, 10.0, 10.0));
        let k = 10011.0 / 10012.0;
        assert!((f.x[0] - (5.0 + k * 1.0)).abs() < 1e-9);
    }
}

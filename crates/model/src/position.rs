//! DETR's 2D sine positional encoding (Carion et al. 2020, `PositionEmbeddingSine`).
//!
//! For a `H x W` feature map, row `y` and column `x` are 1-based indices (DETR's cumulative
//! sum over an all-valid mask, with `normalize=False` as in the MOT-DETR code). With
//! `F = d_model / 2` features per axis and `dim_t[i] = T^(2 * floor(i / 2) / F)`:
//!
//! ```text
//! pos_y[i] = sin(y / dim_t[i]) for even i, cos(y / dim_t[i]) for odd i   (i < F)
//! pos_x[i] = same with x
//! pos      = [pos_y, pos_x]                                               (2F = d_model)
//! ```
//!
//! The values depend only on `(H, W, d_model)`, so they are computed on the CPU in `f64`
//! and uploaded once per forward pass; nothing here is learnable.

use burn::prelude::*;

/// Sine encoding settings.
#[derive(Config, Debug)]
pub struct SinePositionConfig {
    /// Total width `d_model`; must be even (`d_model / 2` features per axis).
    pub d_model: usize,
    /// Temperature `T` (DETR: 10000).
    #[config(default = 10000.0)]
    pub temperature: f64,
}

impl SinePositionConfig {
    /// Row-major table `[H * W, d_model]` (token `t = y * W + x`), as flat `f32`.
    pub fn table(&self, height: usize, width: usize) -> Vec<f32> {
        let f = self.d_model / 2;
        let dim_t: Vec<f64> = (0..f)
            .map(|i| self.temperature.powf(2.0 * (i / 2) as f64 / f as f64))
            .collect();
        let encode = |v: f64, out: &mut Vec<f32>| {
            for (i, d) in dim_t.iter().enumerate() {
                let a = v / d;
                out.push(if i % 2 == 0 { a.sin() } else { a.cos() } as f32);
            }
        };
        let mut out = Vec::with_capacity(height * width * self.d_model);
        for y in 0..height {
            for x in 0..width {
                encode((y + 1) as f64, &mut out);
                encode((x + 1) as f64, &mut out);
            }
        }
        out
    }

    /// The same encoding at fractional positions, differentiable: `points: [N, 2]` as
    /// `(x, y)` in the table's 1-based token units (token column `x` is at `x + 1`), ->
    /// `[N, d_model]`. A point at a token's centre gets exactly that token's row of
    /// [`Self::table`].
    pub fn encode(&self, points: Tensor<2>) -> Tensor<2> {
        let f = self.d_model / 2;
        let device = points.device();
        let [n, _] = points.dims();
        let inv: Vec<f32> = (0..f)
            .map(|i| (1.0 / self.temperature.powf(2.0 * (i / 2) as f64 / f as f64)) as f32)
            .collect();
        let even: Vec<f32> = (0..f).map(|i| ((i + 1) % 2) as f32).collect();
        let inv = Tensor::<2>::from_data(TensorData::new(inv, [1, f]), &device);
        let even = Tensor::<2>::from_data(TensorData::new(even, [1, f]), &device);
        let axis = |v: Tensor<2>| {
            // [N, 1] * [1, F] -> [N, F]; sin on even features, cos on odd ones.
            let a = v * inv.clone();
            a.clone().sin() * even.clone() + a.cos() * (even.clone().neg() + 1.0)
        };
        let x = points.clone().slice([0..n, 0..1]);
        let y = points.slice([0..n, 1..2]);
        Tensor::cat(vec![axis(y), axis(x)], 1)
    }

    /// `[1, H * W, d_model]` tensor on `device`, broadcastable over the batch.
    pub fn tensor(&self, height: usize, width: usize, device: &Device) -> Tensor<3> {
        let data = TensorData::new(self.table(height, width), [1, height * width, self.d_model]);
        Tensor::from_data(data, device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_values_of_first_token_and_layout() {
        let cfg = SinePositionConfig::new(8);
        let t = cfg.table(2, 3);
        assert_eq!(t.len(), 2 * 3 * 8);
        // F = 4, dim_t = [1, 1, 100, 100].
        // Token (y=0, x=0) -> y = x = 1: [sin 1, cos 1, sin .01, cos .01] twice.
        let first = [1f64.sin(), 1f64.cos(), 0.01f64.sin(), 0.01f64.cos()];
        for i in 0..4 {
            assert!((t[i] as f64 - first[i]).abs() < 1e-7);
            assert!((t[4 + i] as f64 - first[i]).abs() < 1e-7);
        }
        // Token (y=1, x=2) = index 5: y = 2, x = 3.
        let tok = &t[5 * 8..6 * 8];
        assert!((tok[0] as f64 - 2f64.sin()).abs() < 1e-7);
        assert!((tok[4] as f64 - 3f64.sin()).abs() < 1e-7);
        assert!((tok[7] as f64 - 0.03f64.cos()).abs() < 1e-7);
    }

    #[test]
    fn encode_at_token_centres_matches_the_table() {
        let device = Device::flex();
        let cfg = SinePositionConfig::new(16);
        let (h, w) = (3, 5);
        let table = cfg.table(h, w);
        // (x, y) 1-based: token (row 2, column 4) and (row 0, column 1).
        let pts =
            Tensor::<2>::from_data(TensorData::new(vec![5f32, 3.0, 2.0, 1.0], [2, 2]), &device);
        let enc = cfg.encode(pts).into_data().try_to_vec::<f32>().unwrap();
        for (k, tok) in [2 * w + 4, 1].into_iter().enumerate() {
            for i in 0..16 {
                assert!(
                    (enc[k * 16 + i] - table[tok * 16 + i]).abs() < 1e-5,
                    "{k} {i}"
                );
            }
        }
    }
}

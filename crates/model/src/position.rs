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
}

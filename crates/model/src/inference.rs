//! Inference: one frame in, detections with re-ID embeddings out.
//!
//! As in the reference code: every query whose most probable class is not background is a
//! detection (no score threshold), its score is that class's probability, then greedy NMS at
//! IoU 0.4 over all classes. Images run at their native resolution (any size >= 32 x 32; the
//! backbone maps it to `ceil(H/s) x ceil(W/s)` tokens, `s` = 32 or 16). The 3D position of a detection is
//! the caller's to compute from the point cloud (`motdetr_geometry`).

use burn::module::Module;
use burn::prelude::*;
use burn::tensor::activation::softmax;
use motdetr_geometry::{BoxCxcywh, BoxXywh, nms};

use crate::config::{InputKind, MotDetrConfig};
use crate::error::ModelError;
use crate::fairmot::{DecodeConfig, decode};
use crate::loss::matcher::to_f32;
use crate::motdetr::MotDetr;
use crate::network::{Network, NetworkConfig};

/// IoU threshold of the post-processing NMS (reference code: 0.4).
pub const NMS_IOU: f64 = 0.4;

/// Smallest accepted image side: one token after the stride-32 backbone needs 32 pixels to
/// be meaningful (smaller images would still run but see mostly padding).
pub const MIN_SIDE: usize = 32;

/// A borrowed 3-channel image, row-major, channels interleaved (`HWC`): pixel `(x, y)`
/// channel `c` is `data[(y * width + x) * 3 + c]`.
///
/// RGB is in `[0, 1]` (no mean/std normalisation). XYZ is the workspace-normalised point
/// cloud (each axis in `[0, 1]`, invalid points already 0).
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a> {
    pub width: usize,
    pub height: usize,
    pub data: &'a [f32],
}

impl<'a> ImageView<'a> {
    pub fn new(width: usize, height: usize, data: &'a [f32]) -> Self {
        Self {
            width,
            height,
            data,
        }
    }

    fn check(&self, what: &'static str) -> Result<(), ModelError> {
        if self.data.len() != self.width * self.height * 3 {
            return Err(ModelError::Shape {
                what,
                expected: format!(
                    "{} x {} x 3 = {} values",
                    self.height,
                    self.width,
                    self.width * self.height * 3
                ),
                got: format!("{} values", self.data.len()),
            });
        }
        if self.width < MIN_SIDE || self.height < MIN_SIDE {
            return Err(ModelError::TooSmall {
                what,
                width: self.width,
                height: self.height,
                min: MIN_SIDE,
            });
        }
        if let Some(index) = self.data.iter().position(|v| !v.is_finite()) {
            return Err(ModelError::NonFinite {
                what,
                index,
                value: self.data[index],
            });
        }
        Ok(())
    }

    /// `[1, 3, H, W]` tensor (HWC -> CHW).
    pub fn to_tensor(&self, device: &Device) -> Tensor<4> {
        let (w, h) = (self.width, self.height);
        let mut chw = vec![0f32; 3 * w * h];
        for (p, px) in self.data.chunks_exact(3).enumerate() {
            for c in 0..3 {
                chw[c * w * h + p] = px[c];
            }
        }
        Tensor::from_data(TensorData::new(chw, [1, 3, h, w]), device)
    }
}

/// One detected object.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Box in pixels of the input image (top-left corner and size).
    pub bbox: BoxXywh,
    /// Probability of `class`.
    pub score: f64,
    /// Object class in `0..num_classes`.
    pub class: usize,
    /// `reid_dim`-dimensional appearance embedding (not normalised).
    pub embedding: Vec<f32>,
}

/// A network ready for inference on one device: MOT-DETR (every non-background query, then
/// NMS) or FairMOT ([`crate::fairmot::decode()`] with FairMOT's published thresholds, no NMS:
/// its peaks are already one per object).
#[derive(Debug)]
pub struct Detector {
    model: Network,
    input: InputKind,
    device: Device,
    nms_iou: f64,
    decode: DecodeConfig,
}

impl Detector {
    /// Wraps a network that lives on `device` (put in inference mode: no dropout, no
    /// autodiff graph).
    pub fn new(model: MotDetr, config: &MotDetrConfig, device: Device) -> Self {
        Self::of_network(Network::MotDetr(model), &config.clone().into(), device)
    }

    /// [`Detector::new`] for either network.
    pub fn of_network(model: Network, config: &NetworkConfig, device: Device) -> Self {
        Self {
            model: model.valid(),
            input: config.input(),
            device,
            nms_iou: NMS_IOU,
            decode: DecodeConfig::new(),
        }
    }

    /// Changes the NMS threshold (default [`NMS_IOU`]).
    pub fn with_nms_iou(mut self, iou: f64) -> Self {
        self.nms_iou = iou;
        self
    }

    pub fn model(&self) -> &Network {
        &self.model
    }

    /// Detections of one frame, best score first.
    ///
    /// `xyz` is required by the 3D variant (same size as `rgb`) and ignored by the 2D one.
    /// Wrong sizes, a missing XYZ image and non-finite values are errors.
    pub fn detect(
        &self,
        rgb: ImageView<'_>,
        xyz: Option<ImageView<'_>>,
    ) -> Result<Vec<Detection>, ModelError> {
        rgb.check("rgb image")?;
        let xyz = match (self.input, xyz) {
            (InputKind::RgbXyz, None) => return Err(ModelError::MissingXyz { variant: "3d" }),
            (InputKind::RgbXyz, Some(x)) => {
                x.check("xyz image")?;
                if (x.width, x.height) != (rgb.width, rgb.height) {
                    return Err(ModelError::Shape {
                        what: "xyz image",
                        expected: format!("{} x {} like the rgb image", rgb.width, rgb.height),
                        got: format!("{} x {}", x.width, x.height),
                    });
                }
                Some(x.to_tensor(&self.device))
            }
            (InputKind::Rgb, _) => None,
        };
        let model = match &self.model {
            Network::MotDetr(m) => m,
            Network::FairMot(m) => {
                let out = m.forward(rgb.to_tensor(&self.device));
                let found = decode(&out, &self.decode).pop().unwrap_or_default();
                return Ok(found
                    .into_iter()
                    .map(|d| Detection {
                        bbox: d.bbox.to_xywh(),
                        score: d.score as f64,
                        class: 0,
                        embedding: d.embedding,
                    })
                    .collect());
            }
        };
        let out = model.forward(rgb.to_tensor(&self.device), xyz);
        let [_, n, k1] = out.logits.dims();
        let reid_dim = out.embeddings.dims()[2];
        let probs = to_f32(softmax(out.logits, 2));
        let boxes = to_f32(out.boxes);
        let embeddings = to_f32(out.embeddings);
        let (w, h) = (rgb.width as f64, rgb.height as f64);
        let mut dets = Vec::new();
        for q in 0..n {
            let p = &probs[q * k1..(q + 1) * k1];
            // Top-1 over all classes including background (first maximum on ties).
            let (class, score) =
                p.iter()
                    .enumerate()
                    .fold((0, f32::NEG_INFINITY), |best, (c, &v)| {
                        if v > best.1 { (c, v) } else { best }
                    });
            if class == k1 - 1 {
                continue;
            }
            let b = &boxes[4 * q..4 * q + 4];
            let bbox = BoxCxcywh::new(
                b[0] as f64 * w,
                b[1] as f64 * h,
                b[2] as f64 * w,
                b[3] as f64 * h,
            )
            .to_xywh();
            dets.push(Detection {
                bbox,
                score: score as f64,
                class,
                embedding: embeddings[q * reid_dim..(q + 1) * reid_dim].to_vec(),
            });
        }
        let corners: Vec<_> = dets.iter().map(|d| d.bbox.to_xyxy()).collect();
        let scores: Vec<f64> = dets.iter().map(|d| d.score).collect();
        let keep = nms(&corners, &scores, self.nms_iou);
        Ok(keep.into_iter().map(|i| dets[i].clone()).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn detector(preset: &str) -> Detector {
        let device = Device::flex();
        let cfg = MotDetrConfig::preset(preset).unwrap().with_num_ids(3);
        Detector::new(cfg.init_seeded(&device, 1), &cfg, device)
    }

    fn image(w: usize, h: usize) -> Vec<f32> {
        (0..w * h * 3)
            .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
            .collect()
    }

    #[test]
    fn detections_are_in_pixels_and_suppressed() {
        let det = detector("tiny-3d");
        let (w, h) = (96, 64);
        let rgb = image(w, h);
        let dets = det
            .detect(ImageView::new(w, h, &rgb), Some(ImageView::new(w, h, &rgb)))
            .unwrap();
        assert!(dets.len() <= 10);
        for (i, d) in dets.iter().enumerate() {
            assert_eq!(d.embedding.len(), 128);
            assert!(d.score > 0.0 && d.score <= 1.0 && d.class == 0);
            assert!(d.bbox.w >= 0.0 && d.bbox.w <= w as f64 && d.bbox.h <= h as f64);
            for e in &dets[i + 1..] {
                assert!(motdetr_geometry::iou_xywh(d.bbox, e.bbox) <= NMS_IOU);
                assert!(e.score <= d.score);
            }
        }
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let det3 = detector("tiny-3d");
        let det2 = detector("tiny-2d");
        let ok = image(64, 64);
        fn v(d: &[f32]) -> ImageView<'_> {
            ImageView::new(64, 64, d)
        }
        // Missing XYZ for the 3D model.
        assert!(matches!(
            det3.detect(v(&ok), None),
            Err(ModelError::MissingXyz { .. })
        ));
        // 2D model ignores XYZ and runs without it.
        assert!(det2.detect(v(&ok), None).is_ok());
        // Wrong length.
        let short = &ok[..ok.len() - 1];
        assert!(matches!(
            det2.detect(ImageView::new(64, 64, short), None),
            Err(ModelError::Shape { .. })
        ));
        // XYZ of another size.
        let small = image(32, 64);
        assert!(matches!(
            det3.detect(v(&ok), Some(ImageView::new(32, 64, &small))),
            Err(ModelError::Shape {
                what: "xyz image",
                ..
            })
        ));
        // NaN.
        let mut nan = ok.clone();
        nan[17] = f32::NAN;
        assert!(matches!(
            det3.detect(v(&ok), Some(v(&nan))),
            Err(ModelError::NonFinite {
                what: "xyz image",
                index: 17,
                ..
            })
        ));
        // Too small.
        let tiny = image(16, 16);
        assert!(matches!(
            det2.detect(ImageView::new(16, 16, &tiny), None),
            Err(ModelError::TooSmall { .. })
        ));
    }
}

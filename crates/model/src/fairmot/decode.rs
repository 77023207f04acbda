//! Detections from the network's maps, as FairMOT's `mot_decode` and its tracker's
//! post-processing:
//!
//! ```text
//! score   = sigmoid(heatmap)
//! peaks   = cells equal to the maximum of their 3x3 neighbourhood (CenterNet's max-pool NMS)
//! top K   = the K best peaks (K = 500), kept if score > conf_threshold (0.4)
//! centre  = (x + offset_x, y + offset_y);  box = (cx - l, cy - t, cx + r, cy + b) * 4 px
//! embed   = embedding at the peak cell / its L2 norm
//! ```
//!
//! Runs on the host after one read of the heatmap, size and offset maps (a few values per
//! cell) and of the embeddings of the kept peaks only.

use burn::prelude::*;
use motdetr_geometry::BoxXyxy;

use super::loss::{gather_cells, l2_normalise};
use super::{FairMotOutput, STRIDE};
use crate::loss::matcher::to_f32;

/// Decoding thresholds (FairMOT's `K` and `conf_thres`).
#[derive(Config, Debug)]
pub struct DecodeConfig {
    /// Peaks kept before the threshold, per image.
    #[config(default = 500)]
    pub top_k: usize,
    /// Lowest score kept (exclusive, as FairMOT's `dets[:, 4] > conf_thres`).
    #[config(default = 0.4)]
    pub conf_threshold: f64,
}

/// One detection.
#[derive(Debug, Clone, PartialEq)]
pub struct FairMotDetection {
    /// Box in input pixels.
    pub bbox: BoxXyxy,
    /// Heatmap score in `(0, 1)`.
    pub score: f32,
    /// L2-normalised re-ID embedding.
    pub embedding: Vec<f32>,
    /// `(x, y)` of the peak cell in the output map.
    pub cell: (usize, usize),
}

/// Detections of every image of `out`, best first.
pub fn decode(out: &FairMotOutput, cfg: &DecodeConfig) -> Vec<Vec<FairMotDetection>> {
    let [b, _, h, w] = out.heatmap.dims();
    let cells = h * w;
    let logits = to_f32(out.heatmap.clone());
    let size = to_f32(out.size.clone());
    let offset = to_f32(out.offset.clone());
    let s = STRIDE as f64;
    let mut kept: Vec<Vec<(usize, f32)>> = Vec::with_capacity(b);
    for i in 0..b {
        let score: Vec<f32> = logits[i * cells..(i + 1) * cells]
            .iter()
            .map(|&x| 1.0 / (1.0 + (-x).exp()))
            .collect();
        let mut peaks: Vec<(usize, f32)> = (0..cells)
            .filter(|&c| is_peak(&score, [h, w], c))
            .map(|c| (c, score[c]))
            .collect();
        // Best first; equal scores in cell order, so the result does not depend on the sort.
        peaks.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        peaks.truncate(cfg.top_k);
        peaks.retain(|&(_, v)| v as f64 > cfg.conf_threshold);
        kept.push(peaks);
    }
    let flat: Vec<i64> = kept
        .iter()
        .enumerate()
        .flat_map(|(i, p)| p.iter().map(move |&(c, _)| (i * cells + c) as i64))
        .collect();
    let d = out.embedding.dims()[1];
    let embeddings = if flat.is_empty() {
        Vec::new()
    } else {
        to_f32(l2_normalise(gather_cells(out.embedding.clone(), flat)))
    };
    let mut rows = embeddings.chunks_exact(d.max(1));
    kept.into_iter()
        .enumerate()
        .map(|(i, peaks)| {
            peaks
                .into_iter()
                .map(|(c, score)| {
                    let at = |map: &[f32], ch: usize, channels: usize| {
                        map[(i * channels + ch) * cells + c] as f64
                    };
                    let (x, y) = (c % w, c / w);
                    let cx = x as f64 + at(&offset, 0, 2);
                    let cy = y as f64 + at(&offset, 1, 2);
                    let bbox = BoxXyxy::new(
                        (cx - at(&size, 0, 4)) * s,
                        (cy - at(&size, 1, 4)) * s,
                        (cx + at(&size, 2, 4)) * s,
                        (cy + at(&size, 3, 4)) * s,
                    );
                    FairMotDetection {
                        bbox,
                        score,
                        embedding: rows.next().map(<[f32]>::to_vec).unwrap_or_default(),
                        cell: (x, y),
                    }
                })
                .collect()
        })
        .collect()
}

/// Whether cell `c` is the maximum of its 3x3 neighbourhood (ties kept, as `hmax == heat`
/// after a 3x3 max pooling with padding).
fn is_peak(score: &[f32], [h, w]: [usize; 2], c: usize) -> bool {
    let (x, y) = (c % w, c / w);
    let v = score[c];
    for ny in y.saturating_sub(1)..(y + 2).min(h) {
        for nx in x.saturating_sub(1)..(x + 2).min(w) {
            if score[ny * w + nx] > v {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::super::target::{FairMotImage, FairMotTargets};
    use super::*;
    use motdetr_geometry::{BoxXywh, iou_xyxy};

    /// A hand-made perfect output: the targets' own heatmap (as logits), sizes and offsets
    /// written at the centres; decoding gives the boxes back, with their embeddings
    /// normalised, and nothing else above the threshold.
    #[test]
    fn a_perfect_output_decodes_to_the_boxes() {
        let device = Device::flex();
        let boxes = vec![
            BoxXywh::new(10.0, 12.0, 30.0, 20.0),
            BoxXywh::new(57.0, 30.0, 22.0, 31.0),
            BoxXywh::new(4.0, 50.0, 13.0, 9.0),
        ];
        let (hh, ww) = (70, 90);
        let img = FairMotImage {
            ids: vec![None; boxes.len()],
            boxes: boxes.clone(),
        };
        let t = FairMotTargets::new(&[FairMotImage::default(), img], [hh, ww], 10).unwrap();
        let [h, w] = t.grid;
        let cells = h * w;
        // Heatmap 1.0 -> a large logit, Gaussian values -> their logits, 0 -> -10.
        let logits: Vec<f32> = t
            .heatmap
            .iter()
            .map(|&p| {
                let p = (p as f64).clamp(1e-6, 1.0 - 1e-6);
                (p / (1.0 - p)).ln() as f32
            })
            .collect();
        let mut size = vec![0f32; 2 * 4 * cells];
        let mut offset = vec![0f32; 2 * 2 * cells];
        let d = 3;
        let mut emb = vec![0f32; 2 * d * cells];
        for (i, k) in t.objects() {
            let slot = i * t.max_objects + k;
            let c = t.index[slot] as usize;
            for ch in 0..4 {
                size[(i * 4 + ch) * cells + c] = t.size[slot * 4 + ch];
            }
            for ch in 0..2 {
                offset[(i * 2 + ch) * cells + c] = t.offset[slot * 2 + ch];
            }
            for ch in 0..d {
                emb[(i * d + ch) * cells + c] = (k + ch) as f32 + 1.0;
            }
        }
        let map = |v: Vec<f32>, c: usize| {
            Tensor::<4>::from_data(TensorData::new(v, [2, c, h, w]), &device)
        };
        let out = FairMotOutput {
            heatmap: map(logits, 1),
            size: map(size, 4),
            offset: map(offset, 2),
            embedding: map(emb, d),
        };
        let dets = decode(&out, &DecodeConfig::new());
        assert!(dets[0].is_empty());
        assert_eq!(dets[1].len(), 3, "{:?}", dets[1]);
        for (k, b) in boxes.iter().enumerate() {
            let want = b.to_xyxy();
            let det = dets[1]
                .iter()
                .find(|d| iou_xyxy(d.bbox, want) > 0.99)
                .unwrap_or_else(|| panic!("box {k} not found in {:?}", dets[1]));
            for (got, v) in [
                (det.bbox.x0, want.x0),
                (det.bbox.y0, want.y0),
                (det.bbox.x1, want.x1),
                (det.bbox.y1, want.y1),
            ] {
                assert!(
                    (got - v).abs() < 1e-4,
                    "box {k}: {:?} vs {want:?}",
                    det.bbox
                );
            }
            let raw: Vec<f32> = (0..d).map(|ch| (k + ch) as f32 + 1.0).collect();
            let n = raw.iter().map(|v| v * v).sum::<f32>().sqrt();
            for (e, r) in det.embedding.iter().zip(&raw) {
                assert!((e - r / n).abs() < 1e-6);
            }
            assert!(det.score > 0.99);
        }
        // Best first; K = 1 keeps one; a threshold above every score keeps none.
        assert!(dets[1].windows(2).all(|p| p[0].score >= p[1].score));
        assert_eq!(decode(&out, &DecodeConfig::new().with_top_k(1))[1].len(), 1);
        assert!(decode(&out, &DecodeConfig::new().with_conf_threshold(0.999_999_9))[1].is_empty());
    }

    #[test]
    fn peaks_are_3x3_maxima_with_ties_kept() {
        let s = [0.1, 0.5, 0.5, 0.2, 0.9, 0.3, 0.0, 0.1, 0.3f32];
        // 3 x 3 map: only the centre (0.9) dominates its neighbourhood...
        let peaks: Vec<usize> = (0..9).filter(|&c| is_peak(&s, [3, 3], c)).collect();
        assert_eq!(peaks, [4]);
        // ... and on a 1 x 4 row the tie 0.5, 0.5 keeps both.
        let row = [0.1, 0.5, 0.5, 0.2f32];
        let peaks: Vec<usize> = (0..4).filter(|&c| is_peak(&row, [1, 4], c)).collect();
        assert_eq!(peaks, [1, 2]);
    }
}

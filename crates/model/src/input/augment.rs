//! Training augmentation, as in the reference code (reference-implementation.md):
//!
//! 1. pose noise on the camera pose before the cloud goes to the world frame (code:
//!    world translation U(±0.005 m) per axis; paper: 6-DoF Gaussian, std 0.005);
//! 2. with probability 0.5 a random crop, centre U(0.3, 0.7) and size U(0.4, 0.9) of the
//!    image per axis, the same on RGB and XYZ, boxes clipped and empty ones dropped;
//! 3. colour jitter on RGB (brightness, contrast, saturation, and hue when asked for; the
//!    reference's strengths are not published, ours are below);
//! 4. the batch is resized to one size drawn from [`AugmentConfig::sizes`] (multi-scale;
//!    aspect not kept): RGB bilinear, XYZ nearest-neighbour (blending would mix the 0 of
//!    "no return" into real coordinates and invent points between surfaces).
//!
//! Hue is not jittered by default ([`AugmentConfig::hue`] = 0): ripeness is a hue (a green
//! and a red tomato differ in little else), so a hue shift blurs the colour cue that tells
//! fruit of different ripeness apart, for detection and for the re-ID embeddings alike. The
//! paper lists hue among its colour augmentations, so its presets' recipe turns it on
//! (`cargo xtask train --hue 0.05`, docs/RECIPE.md).

use burn::prelude::*;
use motdetr_geometry::{BoxXywh, PoseNoise};
use rand::{Rng, RngExt};

use super::view::TrainingView;
use crate::error::ModelError;

/// The longest side a training input may be resized to: 4x the paper's largest (960). The
/// batch buffers are allocated up front, so a mistyped size is refused instead of aborting
/// on allocation.
pub const MAX_INPUT_SIDE: usize = 4096;

/// Augmentation and multi-scale settings (saved with the run).
#[derive(Config, Debug)]
pub struct AugmentConfig {
    /// Probability of the random crop.
    #[config(default = 0.5)]
    pub crop_probability: f64,
    /// Range of the crop centre, as a fraction of the image side (each axis drawn alone).
    #[config(default = "[0.3, 0.7]")]
    pub crop_centre: [f64; 2],
    /// Range of the crop size, as a fraction of the image side (each axis drawn alone).
    #[config(default = "[0.4, 0.9]")]
    pub crop_size: [f64; 2],
    /// Brightness factor drawn from `1 ± brightness`.
    #[config(default = 0.2)]
    pub brightness: f64,
    /// Contrast factor drawn from `1 ± contrast` (blend with the mean grey).
    #[config(default = 0.2)]
    pub contrast: f64,
    /// Saturation factor drawn from `1 ± saturation` (blend with the grey image).
    #[config(default = 0.2)]
    pub saturation: f64,
    /// Hue shift drawn from `± hue` turns of the hue circle (torchvision's `ColorJitter`
    /// convention, at most 0.5), applied after saturation; value and saturation of every
    /// pixel are kept. 0 (the default) draws nothing and leaves the image as it was: ripeness
    /// is a hue, and shifting it mixes up the ripeness signal of the tomatoes' colour. The
    /// paper jitters hue (strength not published; its presets' recipe uses 0.05).
    #[config(default = 0.0)]
    pub hue: f64,
    /// Camera-pose noise before the world transform.
    #[config(default = "PoseNoise::CODE_TRAINING")]
    pub pose_noise: PoseNoise,
    /// Batch sizes `[height, width]` to draw from, one per batch. The reference list is
    /// for 960 x 540 images; scale it with the data (see [`AugmentConfig::scaled_sizes`]).
    #[config(default = "AugmentConfig::REFERENCE_SIZES.to_vec()")]
    pub sizes: Vec<[usize; 2]>,
}

/// One augmented image with its targets, `HWC`.
#[derive(Debug, Clone)]
pub struct Sample {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<f32>,
    pub xyz: Option<Vec<f32>>,
    /// Pixel boxes of this sample.
    pub boxes: Vec<BoxXywh>,
    pub ids: Vec<Option<usize>>,
}

impl AugmentConfig {
    /// The reference code's multi-scale sizes `[height, width]`.
    pub const REFERENCE_SIZES: [[usize; 2]; 6] = [
        [512, 512],
        [640, 640],
        [540, 960],
        [378, 672],
        [432, 768],
        [486, 864],
    ];

    /// The reference sizes times `factor` (e.g. 0.5 for 480 x 270 data), each side rounded
    /// and at least 32.
    pub fn scaled_sizes(factor: f64) -> Vec<[usize; 2]> {
        Self::REFERENCE_SIZES
            .iter()
            .map(|&[h, w]| {
                let s = |v: usize| ((v as f64 * factor).round() as usize).max(32);
                [s(h), s(w)]
            })
            .collect()
    }

    /// One training size written `HxW` (`"270x480"`: height 270, width 480), as a command
    /// line gives it; the error says what is wrong with the text.
    pub fn parse_size(text: &str) -> Result<[usize; 2], String> {
        let (h, w) = text
            .split_once('x')
            .ok_or_else(|| format!("`{text}`: expected HxW, e.g. 270x480"))?;
        let side = |v: &str, name: &str| match v.trim().parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!(
                "`{text}`: the {name} `{v}` is not a whole number above 0"
            )),
        };
        Ok([side(h, "height")?, side(w, "width")?])
    }

    /// No augmentation at all, one fixed size: for overfitting checks and tests.
    pub fn none(size: [usize; 2]) -> Self {
        Self::new()
            .with_crop_probability(0.0)
            .with_brightness(0.0)
            .with_contrast(0.0)
            .with_saturation(0.0)
            .with_hue(0.0)
            .with_pose_noise(PoseNoise::None)
            .with_sizes(vec![size])
    }

    /// Rejects values that would make sampling panic or produce garbage.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |field, message: String| Err(ModelError::Config { field, message });
        if !(0.0..=1.0).contains(&self.crop_probability) {
            return bad(
                "crop_probability",
                format!("{} not in [0, 1]", self.crop_probability),
            );
        }
        for (field, [lo, hi]) in [
            ("crop_centre", self.crop_centre),
            ("crop_size", self.crop_size),
        ] {
            if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= hi && hi <= 1.0) {
                return bad(
                    field,
                    format!("[{lo}, {hi}] must satisfy 0 < lo <= hi <= 1"),
                );
            }
        }
        for (field, v) in [
            ("brightness", self.brightness),
            ("contrast", self.contrast),
            ("saturation", self.saturation),
        ] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return bad(field, format!("{v} not in [0, 1)"));
            }
        }
        if !(self.hue.is_finite() && (0.0..=0.5).contains(&self.hue)) {
            return bad("hue", format!("{} not in [0, 0.5]", self.hue));
        }
        if self.sizes.is_empty()
            || self
                .sizes
                .iter()
                .any(|&[h, w]| h < 32 || w < 32 || h > MAX_INPUT_SIDE || w > MAX_INPUT_SIDE)
        {
            return bad(
                "sizes",
                format!(
                    "{:?}: need at least one, sides in [32, {MAX_INPUT_SIDE}]",
                    self.sizes
                ),
            );
        }
        self.pose_noise.validate().map_err(|e| ModelError::Config {
            field: "pose_noise",
            message: e.to_string(),
        })
    }

    /// Augments `view` (pose noise, crop, jitter) at the view's resolution, its cloud
    /// normalised by the view's own [`TrainingView::normalisation`]; the resize to the batch
    /// size is [`resize`].
    pub fn sample<R: Rng + ?Sized>(
        &self,
        view: &TrainingView,
        need_xyz: bool,
        rng: &mut R,
    ) -> Result<Sample, ModelError> {
        // Draw order is fixed (pose, crop, jitter) so that a seed gives one sample.
        let xyz = if need_xyz {
            let cloud = view
                .cloud_camera
                .as_ref()
                .ok_or_else(|| ModelError::Input {
                    what: format!("view `{}`", view.name),
                    message: "no point cloud loaded for a 3D model".into(),
                })?;
            let pose = self
                .pose_noise
                .apply(&view.pose, rng)
                .map_err(|e| ModelError::Config {
                    field: "pose_noise",
                    message: e.to_string(),
                })?;
            Some(
                view.normalisation
                    .limits
                    .normalise_hwc(&cloud.to_world(&pose)),
            )
        } else {
            None
        };
        let mut s = Sample {
            width: view.width,
            height: view.height,
            rgb: view.rgb.clone(),
            xyz,
            boxes: view.boxes.clone(),
            ids: view.ids.clone(),
        };
        if rng.random::<f64>() < self.crop_probability {
            let (w, h) = (s.width as f64, s.height as f64);
            let cw = (rng.random_range(self.crop_size[0]..=self.crop_size[1]) * w).round();
            let ch = (rng.random_range(self.crop_size[0]..=self.crop_size[1]) * h).round();
            let cx = rng.random_range(self.crop_centre[0]..=self.crop_centre[1]) * w;
            let cy = rng.random_range(self.crop_centre[0]..=self.crop_centre[1]) * h;
            let cw = (cw as usize).clamp(1, s.width);
            let ch = (ch as usize).clamp(1, s.height);
            let x0 = ((cx - cw as f64 / 2.0).round().max(0.0) as usize).min(s.width - cw);
            let y0 = ((cy - ch as f64 / 2.0).round().max(0.0) as usize).min(s.height - ch);
            s = crop(s, x0, y0, cw, ch);
        }
        jitter(&mut s.rgb, self, rng);
        Ok(s)
    }
}

/// Cuts `[x0, x0 + cw) x [y0, y0 + ch)`; boxes are clipped to it and dropped when less than
/// one pixel wide or high remains.
pub fn crop(s: Sample, x0: usize, y0: usize, cw: usize, ch: usize) -> Sample {
    let cut = |img: &[f32]| {
        let mut out = Vec::with_capacity(cw * ch * 3);
        for y in y0..y0 + ch {
            let row = (y * s.width + x0) * 3;
            out.extend_from_slice(&img[row..row + cw * 3]);
        }
        out
    };
    let rgb = cut(&s.rgb);
    let xyz = s.xyz.as_deref().map(cut);
    let (fx0, fy0, fx1, fy1) = (x0 as f64, y0 as f64, (x0 + cw) as f64, (y0 + ch) as f64);
    let mut boxes = Vec::new();
    let mut ids = Vec::new();
    for (b, id) in s.boxes.iter().zip(&s.ids) {
        let l = b.x.max(fx0);
        let t = b.y.max(fy0);
        let r = (b.x + b.w).min(fx1);
        let btm = (b.y + b.h).min(fy1);
        if r - l >= 1.0 && btm - t >= 1.0 {
            boxes.push(BoxXywh::new(l - fx0, t - fy0, r - l, btm - t));
            ids.push(*id);
        }
    }
    Sample {
        width: cw,
        height: ch,
        rgb,
        xyz,
        boxes,
        ids,
    }
}

/// Brightness, contrast, saturation, in that order, each factor from `1 ± strength`;
/// results clamped to `[0, 1]`; then the hue shift (drawn after the three factors, and only
/// when [`AugmentConfig::hue`] > 0, so that without it the draws and the output are those
/// of the jitter without hue).
fn jitter<R: Rng + ?Sized>(rgb: &mut [f32], cfg: &AugmentConfig, rng: &mut R) {
    let mut factor = |s: f64| {
        if s > 0.0 {
            rng.random_range(1.0 - s..=1.0 + s) as f32
        } else {
            1.0
        }
    };
    let (b, c, sat) = (
        factor(cfg.brightness),
        factor(cfg.contrast),
        factor(cfg.saturation),
    );
    let shift = if cfg.hue > 0.0 {
        rng.random_range(-cfg.hue..=cfg.hue) as f32
    } else {
        0.0
    };
    if !(b == 1.0 && c == 1.0 && sat == 1.0) {
        let grey = |p: &[f32]| 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
        for v in rgb.iter_mut() {
            *v = (*v * b).clamp(0.0, 1.0);
        }
        let n = (rgb.len() / 3).max(1) as f32;
        let mean = rgb.chunks_exact(3).map(grey).sum::<f32>() / n;
        for p in rgb.chunks_exact_mut(3) {
            for v in p.iter_mut() {
                *v = (mean + (*v - mean) * c).clamp(0.0, 1.0);
            }
            let g = grey(p);
            for v in p.iter_mut() {
                *v = (g + (*v - g) * sat).clamp(0.0, 1.0);
            }
        }
    }
    if shift != 0.0 {
        for p in rgb.chunks_exact_mut(3) {
            shift_hue(p, shift);
        }
    }
}

/// Turns the hue of one RGB pixel (`[0, 1]` each) by `turns` of the hue circle through HSV:
/// value (the largest channel) and saturation (chroma / value) stay, up to float rounding;
/// a grey pixel has no hue and is left alone.
pub fn shift_hue(p: &mut [f32], turns: f32) {
    let (r, g, b) = (p[0], p[1], p[2]);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let chroma = max - min;
    if chroma <= 0.0 {
        return;
    }
    // Hue in sextants, [0, 6).
    let h = if max == r {
        ((g - b) / chroma).rem_euclid(6.0)
    } else if max == g {
        (b - r) / chroma + 2.0
    } else {
        (r - g) / chroma + 4.0
    };
    let h = (h + 6.0 * turns).rem_euclid(6.0);
    let x = chroma * (1.0 - (h.rem_euclid(2.0) - 1.0).abs());
    let (r1, g1, b1) = match h as u32 {
        0 => (chroma, x, 0.0),
        1 => (x, chroma, 0.0),
        2 => (0.0, chroma, x),
        3 => (0.0, x, chroma),
        4 => (x, 0.0, chroma),
        _ => (chroma, 0.0, x),
    };
    p[0] = (r1 + min).clamp(0.0, 1.0);
    p[1] = (g1 + min).clamp(0.0, 1.0);
    p[2] = (b1 + min).clamp(0.0, 1.0);
}

/// `#[serde(deserialize_with)]` for an [`AugmentConfig`] inside `run.json`, filling the
/// fields added after the first runs were written, so that older runs still resume:
///
/// | field | value for older files |
/// |-------|-----------------------|
/// | `hue` | 0 (no hue jitter, as they trained) |
pub fn deserialize_augment_filled<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<AugmentConfig, D::Error> {
    use serde::Deserialize;
    let mut value = serde_json::Value::deserialize(deserializer)?;
    if let Some(map) = value.as_object_mut() {
        map.entry("hue").or_insert(0.0.into());
    }
    serde_json::from_value(value).map_err(serde::de::Error::custom)
}

/// Resizes a sample to `width x height`: RGB bilinear (pixel centres aligned, as
/// PyTorch's `align_corners=False`), XYZ nearest-neighbour, boxes scaled.
pub fn resize(s: &Sample, width: usize, height: usize) -> Sample {
    if (width, height) == (s.width, s.height) {
        return s.clone();
    }
    let sx = s.width as f64 / width as f64;
    let sy = s.height as f64 / height as f64;
    let mut rgb = vec![0f32; width * height * 3];
    for y in 0..height {
        let fy = ((y as f64 + 0.5) * sy - 0.5).clamp(0.0, (s.height - 1) as f64);
        let y0 = fy.floor() as usize;
        let y1 = (y0 + 1).min(s.height - 1);
        let wy = (fy - y0 as f64) as f32;
        for x in 0..width {
            let fx = ((x as f64 + 0.5) * sx - 0.5).clamp(0.0, (s.width - 1) as f64);
            let x0 = fx.floor() as usize;
            let x1 = (x0 + 1).min(s.width - 1);
            let wx = (fx - x0 as f64) as f32;
            for c in 0..3 {
                let p = |xx: usize, yy: usize| s.rgb[(yy * s.width + xx) * 3 + c];
                let top = p(x0, y0) * (1.0 - wx) + p(x1, y0) * wx;
                let bottom = p(x0, y1) * (1.0 - wx) + p(x1, y1) * wx;
                rgb[(y * width + x) * 3 + c] = top * (1.0 - wy) + bottom * wy;
            }
        }
    }
    let xyz = s.xyz.as_ref().map(|src| {
        let mut out = vec![0f32; width * height * 3];
        for y in 0..height {
            let yy = (((y as f64 + 0.5) * sy) as usize).min(s.height - 1);
            for x in 0..width {
                let xx = (((x as f64 + 0.5) * sx) as usize).min(s.width - 1);
                let from = (yy * s.width + xx) * 3;
                out[(y * width + x) * 3..(y * width + x) * 3 + 3]
                    .copy_from_slice(&src[from..from + 3]);
            }
        }
        out
    });
    let boxes = s
        .boxes
        .iter()
        .map(|b| BoxXywh::new(b.x / sx, b.y / sy, b.w / sx, b.h / sy))
        .collect();
    Sample {
        width,
        height,
        rgb,
        xyz,
        boxes,
        ids: s.ids.clone(),
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn parse_size_reads_height_by_width_and_names_what_is_wrong() {
        assert_eq!(AugmentConfig::parse_size("270x480"), Ok([270, 480]));
        assert_eq!(AugmentConfig::parse_size(" 32 x 64 "), Ok([32, 64]));
        for (bad, says) in [
            ("270", "expected HxW"),
            ("0x480", "height"),
            ("270x", "width"),
            ("270xNaN", "width"),
            ("-1x5", "height"),
        ] {
            let e = AugmentConfig::parse_size(bad).unwrap_err();
            assert!(e.contains(bad.trim()) && e.contains(says), "{bad}: {e}");
        }
    }

    use super::*;
    use rand::SeedableRng;

    fn sample(w: usize, h: usize) -> Sample {
        Sample {
            width: w,
            height: h,
            rgb: (0..w * h * 3).map(|i| (i % 251) as f32 / 251.0).collect(),
            xyz: Some((0..w * h * 3).map(|i| (i % 7) as f32 / 7.0).collect()),
            boxes: vec![
                BoxXywh::new(2.0, 2.0, 10.0, 6.0),
                BoxXywh::new(30.0, 20.0, 5.0, 5.0),
            ],
            ids: vec![Some(0), Some(1)],
        }
    }

    #[test]
    fn crop_clips_and_drops_boxes_and_cuts_both_images_alike() {
        let s = sample(40, 30);
        let c = crop(s.clone(), 5, 4, 20, 20);
        assert_eq!((c.width, c.height), (20, 20));
        // First box [2, 12) x [2, 8) clipped to [5, 12) x [4, 8) -> shifted by (5, 4).
        assert_eq!(c.boxes, vec![BoxXywh::new(0.0, 0.0, 7.0, 4.0)]);
        assert_eq!(c.ids, vec![Some(0)]);
        // Pixel (0, 0) of the crop is pixel (5, 4) of the original, in both images.
        let at = |img: &[f32], w: usize, x: usize, y: usize| img[(y * w + x) * 3 + 1];
        assert_eq!(at(&c.rgb, 20, 0, 0), at(&s.rgb, 40, 5, 4));
        assert_eq!(
            at(c.xyz.as_ref().unwrap(), 20, 3, 7),
            at(s.xyz.as_ref().unwrap(), 40, 8, 11)
        );
    }

    #[test]
    fn resize_scales_boxes_and_keeps_xyz_values_unblended() {
        let s = sample(40, 30);
        let r = resize(&s, 80, 45);
        assert_eq!(r.rgb.len(), 80 * 45 * 3);
        assert_eq!(r.boxes[0], BoxXywh::new(4.0, 3.0, 20.0, 9.0));
        let allowed: Vec<f32> = (0..7).map(|i| i as f32 / 7.0).collect();
        assert!(r.xyz.unwrap().iter().all(|v| allowed.contains(v)));
        // A constant image stays constant under bilinear resizing.
        let mut flat = s.clone();
        flat.rgb.iter_mut().for_each(|v| *v = 0.25);
        assert!(
            resize(&flat, 33, 57)
                .rgb
                .iter()
                .all(|&v| (v - 0.25).abs() < 1e-6)
        );
    }

    #[test]
    fn same_seed_same_sample_and_validation_names_fields() {
        let view = TrainingView {
            name: "v".into(),
            width: 40,
            height: 30,
            rgb: sample(40, 30).rgb,
            cloud_camera: None,
            pose: motdetr_geometry::CameraPose::identity(),
            normalisation: super::super::InputNormalisation::default(),
            boxes: sample(40, 30).boxes,
            ids: vec![Some(0), Some(1)],
        };
        let cfg = AugmentConfig::new().with_crop_probability(1.0);
        let draw = |seed| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            cfg.sample(&view, false, &mut rng).unwrap()
        };
        let (a, b, c) = (draw(3), draw(3), draw(4));
        assert_eq!(
            (a.width, a.height, &a.rgb, &a.boxes),
            (b.width, b.height, &b.rgb, &b.boxes)
        );
        assert!(a.rgb != c.rgb || a.width != c.width);
        assert!(a.width <= 36 && a.width >= 16);
        // A 3D sample without a cloud is an error, not a panic.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        assert!(cfg.sample(&view, true, &mut rng).is_err());
        assert!(matches!(
            AugmentConfig::new().with_sizes(vec![]).validate(),
            Err(ModelError::Config { field: "sizes", .. })
        ));
    }

    /// Hue, saturation and value of an RGB pixel (hue in turns, [0, 1)).
    fn hsv(p: &[f32]) -> (f32, f32, f32) {
        let max = p[0].max(p[1]).max(p[2]);
        let min = p[0].min(p[1]).min(p[2]);
        let c = max - min;
        let h = if c == 0.0 {
            0.0
        } else if max == p[0] {
            ((p[1] - p[2]) / c).rem_euclid(6.0)
        } else if max == p[1] {
            (p[2] - p[0]) / c + 2.0
        } else {
            (p[0] - p[1]) / c + 4.0
        };
        (h / 6.0, if max > 0.0 { c / max } else { 0.0 }, max)
    }

    #[test]
    fn hue_shift_turns_the_hue_and_keeps_value_and_saturation() {
        let mut red = [1.0f32, 0.0, 0.0];
        shift_hue(&mut red, 1.0 / 3.0);
        assert!(
            (red[0] - 0.0).abs() < 1e-6 && (red[1] - 1.0).abs() < 1e-6 && red[2].abs() < 1e-6,
            "red + 1/3 turn is green: {red:?}"
        );
        let mut grey = [0.4f32, 0.4, 0.4];
        shift_hue(&mut grey, 0.2);
        assert_eq!(grey, [0.4, 0.4, 0.4]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for turns in [0.05f32, -0.3, 0.5, 0.013] {
            for _ in 0..500 {
                let p: [f32; 3] = std::array::from_fn(|_| rng.random::<f32>());
                let (h0, s0, v0) = hsv(&p);
                if s0 < 0.05 {
                    continue; // the hue of a nearly grey pixel is ill-defined
                }
                let mut q = p;
                shift_hue(&mut q, turns);
                let (h1, s1, v1) = hsv(&q);
                let dh = (h1 - h0 - turns).rem_euclid(1.0);
                let dh = dh.min(1.0 - dh);
                assert!(dh < 1e-4, "{p:?} by {turns}: hue {h0} -> {h1}");
                assert!((v1 - v0).abs() < 1e-6, "{p:?}: value {v0} -> {v1}");
                assert!((s1 - s0).abs() < 1e-5, "{p:?}: saturation {s0} -> {s1}");
            }
        }
    }

    /// The jitter as it was before the hue option, kept verbatim to show that `hue = 0`
    /// changes neither the output nor the random stream.
    fn jitter_before_hue<R: Rng + ?Sized>(rgb: &mut [f32], cfg: &AugmentConfig, rng: &mut R) {
        let mut factor = |s: f64| {
            if s > 0.0 {
                rng.random_range(1.0 - s..=1.0 + s) as f32
            } else {
                1.0
            }
        };
        let (b, c, sat) = (
            factor(cfg.brightness),
            factor(cfg.contrast),
            factor(cfg.saturation),
        );
        if b == 1.0 && c == 1.0 && sat == 1.0 {
            return;
        }
        let grey = |p: &[f32]| 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
        for v in rgb.iter_mut() {
            *v = (*v * b).clamp(0.0, 1.0);
        }
        let n = (rgb.len() / 3).max(1) as f32;
        let mean = rgb.chunks_exact(3).map(grey).sum::<f32>() / n;
        for p in rgb.chunks_exact_mut(3) {
            for v in p.iter_mut() {
                *v = (mean + (*v - mean) * c).clamp(0.0, 1.0);
            }
            let g = grey(p);
            for v in p.iter_mut() {
                *v = (g + (*v - g) * sat).clamp(0.0, 1.0);
            }
        }
    }

    #[test]
    fn hue_off_is_bit_identical_to_the_jitter_without_hue() {
        let image = sample(40, 30).rgb;
        for cfg in [
            AugmentConfig::new(),
            AugmentConfig::new().with_contrast(0.0).with_saturation(0.5),
            AugmentConfig::none([32, 32]),
        ] {
            assert_eq!(cfg.hue, 0.0);
            for seed in 0..6 {
                let (mut a, mut b) = (image.clone(), image.clone());
                let mut ra = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                let mut rb = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                jitter(&mut a, &cfg, &mut ra);
                jitter_before_hue(&mut b, &cfg, &mut rb);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(&b), "seed {seed}");
                assert_eq!(ra.random::<u64>(), rb.random::<u64>(), "same draws");
            }
        }
    }

    #[test]
    fn hue_jitter_is_seeded_and_changes_only_the_hue() {
        let image = sample(40, 30).rgb;
        let on = AugmentConfig::new().with_hue(0.1);
        let run = |cfg: &AugmentConfig, seed| {
            let mut out = image.clone();
            jitter(
                &mut out,
                cfg,
                &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed),
            );
            out
        };
        assert_eq!(run(&on, 5), run(&on, 5));
        assert_ne!(run(&on, 5), run(&on, 6));
        // Same seed without hue: the same brightness / contrast / saturation factors, so the
        // two images differ by the hue turn alone: same value and saturation per pixel.
        let (with, without) = (run(&on, 5), run(&AugmentConfig::new(), 5));
        assert_ne!(with, without);
        let mut hue_moved = 0;
        for (p, q) in with.chunks_exact(3).zip(without.chunks_exact(3)) {
            let ((h1, s1, v1), (h0, s0, v0)) = (hsv(p), hsv(q));
            assert!(
                (v1 - v0).abs() < 1e-6 && (s1 - s0).abs() < 1e-5,
                "{p:?} vs {q:?}"
            );
            if s0 > 0.05 && (h1 - h0).abs() > 1e-3 {
                hue_moved += 1;
            }
        }
        assert!(hue_moved > 100, "{hue_moved} pixels changed hue");
        for bad in [0.6, -0.1, f64::NAN] {
            assert!(matches!(
                AugmentConfig::new().with_hue(bad).validate(),
                Err(ModelError::Config { field: "hue", .. })
            ));
        }
    }

    /// A `run.json` written before the hue option reads with hue off.
    #[test]
    fn older_run_files_read_without_hue() {
        #[derive(serde::Deserialize)]
        struct Outer {
            #[serde(deserialize_with = "deserialize_augment_filled")]
            augment: AugmentConfig,
        }
        let mut v = serde_json::to_value(AugmentConfig::new().with_hue(0.2)).unwrap();
        v.as_object_mut().unwrap().remove("hue");
        let outer: Outer = serde_json::from_value(serde_json::json!({ "augment": v })).unwrap();
        assert_eq!(outer.augment.hue, 0.0);
        assert_eq!(outer.augment.brightness, 0.2);
    }
}

//! Epochs and batches: which views, in which order, at which size, with which random draws.
//!
//! Everything random is a pure function of `(seed, epoch, batch)`: the epoch's order is a
//! shuffle seeded by `(seed, epoch)`, each batch's size by `(seed, epoch, batch)`, and each
//! sample's augmentation by `(seed, epoch, batch, slot)`. So a run resumed at any batch
//! sees exactly the data an uninterrupted run would, without storing RNG state, and the
//! samples of a batch can be prepared in parallel.

use burn::prelude::*;
use motdetr_geometry::BoxCxcywh;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::augment::{AugmentConfig, Sample, resize};
use super::view::{IdGroups, TrainingView};
use crate::error::ModelError;
use crate::loss::ImageTargets;
use crate::train::Batch;

/// A group of training views and how often each appears per epoch (the real set is small:
/// the reference repeats it to balance it against the synthetic set).
#[derive(Debug, Clone)]
pub struct TrainingSource {
    pub name: String,
    pub views: Vec<TrainingView>,
    /// Copies of each view per epoch (>= 1).
    pub repeat: usize,
}

/// All training sources plus the batch settings.
#[derive(Debug, Clone)]
pub struct TrainingSet {
    pub sources: Vec<TrainingSource>,
    pub augment: AugmentConfig,
    pub need_xyz: bool,
    /// With the ID loss restricted to each box's own sequence: the identities' groups, from
    /// which every batch image gets its [`ImageTargets::id_classes`]. `None`: all
    /// identities (the reference's).
    pub id_groups: Option<IdGroups>,
}

/// A view reference: `(source, view)`.
pub type ViewRef = (usize, usize);

/// Mixes the parts of a random stream's key into one seed (SplitMix64's finaliser: distinct
/// keys give unrelated streams).
pub fn stream_seed(parts: &[u64]) -> u64 {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &p in parts {
        h ^= p
            .wrapping_add(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(h << 6)
            .wrapping_add(h >> 2);
        let mut z = h;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h = z ^ (z >> 31);
    }
    h
}

impl TrainingSet {
    /// Number of view copies per epoch.
    pub fn epoch_len(&self) -> usize {
        self.sources
            .iter()
            .map(|s| s.views.len() * s.repeat.max(1))
            .sum()
    }

    /// The epoch's batches: every view copy once, shuffled; the last batch may be smaller.
    pub fn epoch_batches(&self, seed: u64, epoch: usize, batch_size: usize) -> Vec<Vec<ViewRef>> {
        let mut all: Vec<ViewRef> = Vec::with_capacity(self.epoch_len());
        for (s, src) in self.sources.iter().enumerate() {
            for _ in 0..src.repeat.max(1) {
                all.extend((0..src.views.len()).map(|v| (s, v)));
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(&[seed, 1, epoch as u64]));
        all.shuffle(&mut rng);
        all.chunks(batch_size.max(1)).map(<[_]>::to_vec).collect()
    }

    /// Builds batch `batch` of epoch `epoch` from `refs` on `device`.
    pub fn make_batch(
        &self,
        refs: &[ViewRef],
        seed: u64,
        epoch: usize,
        batch: usize,
        device: &Device,
    ) -> Result<Batch, ModelError> {
        use rayon::prelude::*;
        let key = [seed, 2, epoch as u64, batch as u64];
        let mut size_rng = ChaCha8Rng::seed_from_u64(stream_seed(&key));
        let [h, w] = self.augment.sizes[size_rng.random_range(0..self.augment.sizes.len())];
        let samples: Vec<Sample> = refs
            .par_iter()
            .enumerate()
            .map(|(slot, &(s, v))| {
                let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(&[
                    seed,
                    3,
                    epoch as u64,
                    batch as u64,
                    slot as u64,
                ]));
                let view = &self.sources[s].views[v];
                let sample = self.augment.sample(view, self.need_xyz, &mut rng)?;
                Ok(resize(&sample, w, h))
            })
            .collect::<Result<_, ModelError>>()?;
        let mut batch = stack(&samples, device);
        if let Some(groups) = &self.id_groups {
            for (t, &(s, v)) in batch.targets.iter_mut().zip(refs) {
                // every box of a view belongs to the view's sequence: the first known one
                // names it
                let Some(&id) = t.ids.iter().flatten().next() else {
                    continue;
                };
                let classes = groups.classes_of(id).ok_or_else(|| ModelError::Input {
                    what: format!("view `{}`", self.sources[s].views[v].name),
                    message: format!(
                        "identity {id} is not in the training set's {} identities",
                        groups.group_of.len()
                    ),
                })?;
                t.id_classes = Some(classes.clone());
            }
        }
        Ok(batch)
    }
}

/// Stacks same-size samples into a [`Batch`]: `[B, 3, H, W]` tensors, boxes normalised to
/// `(cx, cy, w, h)` fractions of the image.
pub fn stack(samples: &[Sample], device: &Device) -> Batch {
    let (w, h) = (samples[0].width, samples[0].height);
    let plane = w * h;
    let to_chw = |hwc: &[f32], out: &mut Vec<f32>| {
        let start = out.len();
        out.resize(start + 3 * plane, 0.0);
        for (p, px) in hwc.chunks_exact(3).enumerate() {
            for c in 0..3 {
                out[start + c * plane + p] = px[c];
            }
        }
    };
    let mut rgb = Vec::with_capacity(samples.len() * 3 * plane);
    let mut xyz = samples[0]
        .xyz
        .as_ref()
        .map(|_| Vec::with_capacity(samples.len() * 3 * plane));
    let mut targets = Vec::with_capacity(samples.len());
    for s in samples {
        debug_assert_eq!((s.width, s.height), (w, h));
        to_chw(&s.rgb, &mut rgb);
        if let (Some(out), Some(x)) = (xyz.as_mut(), s.xyz.as_ref()) {
            to_chw(x, out);
        }
        let mut t = ImageTargets::default();
        for (b, id) in s.boxes.iter().zip(&s.ids) {
            let c = b.to_cxcywh();
            t.boxes.push(BoxCxcywh::new(
                c.cx / w as f64,
                c.cy / h as f64,
                c.w / w as f64,
                c.h / h as f64,
            ));
            t.classes.push(0);
            t.ids.push(*id);
        }
        targets.push(t);
    }
    let shape = [samples.len(), 3, h, w];
    Batch {
        rgb: Tensor::from_data(TensorData::new(rgb, shape), device),
        xyz: xyz.map(|x| Tensor::from_data(TensorData::new(x, shape), device)),
        targets,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use motdetr_geometry::{BoxXywh, CameraPose};

    fn set(n: usize, repeat: usize) -> TrainingSet {
        let view = |i: usize| TrainingView {
            name: format!("v{i}"),
            width: 64,
            height: 48,
            rgb: vec![i as f32 / 10.0; 64 * 48 * 3],
            cloud_camera: None,
            pose: CameraPose::identity(),
            normalisation: crate::input::InputNormalisation::default(),
            boxes: vec![BoxXywh::new(8.0, 8.0, 16.0, 12.0)],
            ids: vec![Some(i)],
        };
        TrainingSet {
            sources: vec![
                TrainingSource {
                    name: "synthetic".into(),
                    views: (0..n).map(view).collect(),
                    repeat: 1,
                },
                TrainingSource {
                    name: "real".into(),
                    views: vec![view(99)],
                    repeat,
                },
            ],
            augment: AugmentConfig::new().with_sizes(vec![[32, 48], [48, 64]]),
            need_xyz: false,
            id_groups: None,
        }
    }

    #[test]
    fn epochs_cover_every_copy_and_are_seeded() {
        let s = set(5, 3);
        let b = s.epoch_batches(7, 0, 2);
        let flat: Vec<ViewRef> = b.concat();
        assert_eq!(flat.len(), 8);
        assert_eq!(
            flat.iter().filter(|r| r.0 == 1).count(),
            3,
            "real view repeated 3x"
        );
        assert_eq!(b, s.epoch_batches(7, 0, 2));
        assert_ne!(b, s.epoch_batches(7, 1, 2));
    }

    /// With identity groups every image gets its sequence's classes; an identity the
    /// table lacks is an error naming the view.
    #[test]
    fn batches_carry_the_sequence_classes_of_their_images() {
        let mut s = set(4, 1);
        s.augment.crop_probability = 0.0;
        let mut table = crate::input::Identities::default();
        // views 0 / 1 are one plant, 2 / 3 another; the real view (id 99 below) a third
        for (i, view) in s.sources[0].views.iter_mut().enumerate() {
            view.ids = vec![Some(table.intern(
                "synthetic",
                &format!("p{}", i / 2),
                i as i64,
            ))];
        }
        s.sources[1].views[0].ids = vec![Some(table.intern("real", "p0", 0))];
        s.id_groups = Some(table.groups());
        let device = Device::flex();
        let b = s
            .make_batch(&[(0, 0), (0, 3), (1, 0)], 1, 0, 0, &device)
            .unwrap();
        let classes: Vec<Vec<usize>> = b
            .targets
            .iter()
            .map(|t| t.id_classes.as_deref().cloned().unwrap())
            .collect();
        assert_eq!(classes, vec![vec![0, 1], vec![2, 3], vec![4]]);
        s.sources[0].views[0].ids = vec![Some(9)];
        let e = s.make_batch(&[(0, 0)], 1, 0, 0, &device).unwrap_err();
        assert!(
            e.to_string().contains("v0") && e.to_string().contains("identity 9"),
            "{e}"
        );
        // without groups nothing is attached
        s.id_groups = None;
        let b = s.make_batch(&[(0, 1)], 1, 0, 0, &device).unwrap();
        assert!(b.targets[0].id_classes.is_none());
    }

    #[test]
    fn batches_are_reproducible_and_normalised() {
        let s = set(4, 1);
        let device = Device::flex();
        let refs = [(0, 1), (0, 2)];
        let a = s.make_batch(&refs, 1, 0, 3, &device).unwrap();
        let b = s.make_batch(&refs, 1, 0, 3, &device).unwrap();
        assert_eq!(a.rgb.dims(), b.rgb.dims());
        assert_eq!(a.rgb.to_data(), b.rgb.to_data());
        assert_eq!(a.targets, b.targets);
        for t in &a.targets {
            for bx in &t.boxes {
                assert!(
                    bx.cx > 0.0 && bx.cx < 1.0 && bx.w > 0.0 && bx.w <= 1.0,
                    "{bx:?}"
                );
            }
        }
    }
}

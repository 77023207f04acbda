//! Data-parallel training on several devices (e.g. GPUs), with Burn's own multi-device
//! mechanism.
//!
//! Burn 0.22 offers two kinds of multi-device training:
//!
//! * burn-train's `MultiDeviceLearningStrategy` (`ExecutionStrategy::MultiDevice`): one model
//!   replica per device made with [`Module::fork`], forward + backward of each device's batch
//!   in its own thread, gradients moved to a main device with [`GradientsParams::to_device`]
//!   and summed with [`GradientsAccumulator`], one optimiser step there
//!   (`MultiDeviceOptim::OptimMainDevice`; `OptimSharded` instead hands a
//!   `MultiGradientsParams` to `ModuleOptimizer::step_multi`). All of these pieces live in
//!   `burn::optim` / `burn::module`, which this crate already builds, so this module is that
//!   strategy written out for our custom step (two learning rates, MOT-DETR loss) without
//!   pulling in burn-train or its `Learner`;
//! * burn-train's DDP strategy (`ExecutionStrategy::DistributedDataParallel`), which
//!   all-reduces gradients during the backward pass (`burn::tensor::distributed::all_reduce`,
//!   `DistributedContext`). Only CUDA implements the collective (flex, ndarray and wgpu panic
//!   or are turned away), so it can neither run with our `gpu` (wgpu) feature nor be tested on
//!   CPU. It is not used.
//!
//! # One step
//!
//! [`DataParallelTrainer::step`] takes one shard (a [`Batch`]) per device, shard `k` on
//! `devices[k]`:
//!
//! 1. replica `k` = the model forked onto `devices[k]` (parameter ids are kept);
//! 2. forward, loss and backward of shard `k` on its device, all shards at once (one thread
//!    each), the loss scaled by `w_k` (below);
//! 3. gradients moved to the main device (`devices[0]`, the [`Trainer`]'s) and summed, the
//!    backbones' and the rest's separately;
//! 4. one AdamW update on the main device (backbones at `backbone_lr_factor`), exactly the
//!    update of [`Trainer::step`]; the next step forks the updated model again.
//!
//! # Loss normalisation across shards
//!
//! Each shard's loss is normalised by its own counts, as [`crate::loss`] does for any batch:
//! L1 and GIoU by the shard's number of boxes, the classification cross-entropy by the
//! shard's query weight (`B_k * N` with the default background weight 1), the ID loss by the
//! shard's number of matched identities. Shard `k` is weighted by its share of the images,
//! `w_k = B_k / B` (`1 / K` for equal shards, i.e. the mean over devices as in PyTorch's
//! DDP), so the optimised loss is `sum_k w_k * L(shard_k)`, and the returned [`LossParts`] are
//! the same weighted means. This equals the loss of the concatenated batch `[b_0; ...; b_K-1]`
//! on one device (and so do the gradients, up to float rounding)
//!
//! * always for the cross-entropy and the `s_det` / `s_id` terms;
//! * for L1 / GIoU when every shard holds the same share of the boxes as of the images
//!   (`n_k / n = B_k / B`), and for the ID loss likewise with matched identities.
//!
//! Otherwise L1 / GIoU differ from the one-device loss: a box in a shard with few boxes
//! weighs more than one in a crowded shard. DETR's own code removes this by all-reducing the
//! box count so that every shard divides by the global `n / K`; here that would need the loss
//! to take the normaliser from outside ([`crate::loss::LossConfig::compute`] counts the
//! batch's boxes itself), which it does not yet.
//!
//! # Devices
//!
//! Flex has a single device (`Device::flex()` is always the same), so two distinct CPU devices
//! are flex and ndarray, which is what the tests use. Listing a device twice is allowed: its
//! shards run one after the other there (gradient accumulation). On GPUs:
//! `Device::wgpu(DeviceKind::DiscreteGpu(i)).autodiff()` for `i` in `0..n` (crate feature
//! `gpu`).

use std::thread;

use burn::module::{Module, ParamId, list_param_ids};
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;

use crate::error::ModelError;
use crate::loss::{LossConfig, LossParts};
use crate::motdetr::MotDetr;
use crate::train::{Batch, Trainer};

/// A [`Trainer`] whose steps run on several devices, one replica per device.
pub struct DataParallelTrainer {
    trainer: Trainer,
    devices: Vec<Device>,
}

/// Gradients of one data-parallel step, summed over the shards on the main device.
#[derive(Debug)]
pub struct DataParallelGrads {
    /// Gradients of the backbones' parameters (updated at `backbone_lr_factor * lr`).
    pub backbone: GradientsParams,
    /// Gradients of all other parameters.
    pub rest: GradientsParams,
    /// The shards' loss parts, weighted by `w_k = B_k / B` (see the module docs).
    pub parts: LossParts,
}

/// What one shard's thread hands back.
type ShardResult = Result<(GradientsParams, GradientsParams, LossParts), ModelError>;

impl DataParallelTrainer {
    /// Spreads `trainer`'s steps over `devices` (autodiff devices, e.g.
    /// `Backend::Flex.training_device()`). `devices[0]` is the main device, where the model and
    /// the optimiser state live, and must be the trainer's device.
    pub fn new(trainer: Trainer, devices: Vec<Device>) -> Result<Self, ModelError> {
        let bad = |message: String| ModelError::Config {
            field: "data-parallel devices",
            message,
        };
        if trainer.model().as_motdetr().is_none() {
            return Err(bad(format!(
                "data-parallel training is MOT-DETR's only, not {}'s",
                trainer.model().kind()
            )));
        }
        match devices.first() {
            None => return Err(bad("no device given".into())),
            Some(main) if main != trainer.device() => {
                return Err(bad(format!(
                    "devices[0] ({main:?}) must be the trainer's device ({:?})",
                    trainer.device()
                )));
            }
            _ => {}
        }
        if let Some(d) = devices.iter().find(|d| !d.is_autodiff()) {
            return Err(bad(format!("{d:?} is not an autodiff device")));
        }
        Ok(Self { trainer, devices })
    }

    pub fn devices(&self) -> &[Device] {
        &self.devices
    }

    /// The wrapped trainer (model, iteration, [`Trainer::save`]). To resume, build a new
    /// `DataParallelTrainer` around [`Trainer::resume`]'s result.
    pub fn trainer(&self) -> &Trainer {
        &self.trainer
    }

    pub fn trainer_mut(&mut self) -> &mut Trainer {
        &mut self.trainer
    }

    pub fn into_trainer(self) -> Trainer {
        self.trainer
    }

    /// One step on `shards` (shard `k` runs on `devices[k]`; at least one shard, at most one
    /// per device); returns the weighted loss before the update (module docs).
    pub fn step(&mut self, shards: &[Batch]) -> Result<LossParts, ModelError> {
        let grads = self.gradients(shards)?;
        self.trainer.apply_gradients(grads.backbone, grads.rest);
        Ok(grads.parts)
    }

    /// [`DataParallelTrainer::step`] on one batch cut into as many shards as there are
    /// devices (see [`split_batch`]).
    pub fn step_batch(&mut self, batch: &Batch) -> Result<LossParts, ModelError> {
        let shards = split_batch(batch, self.devices.len())?;
        self.step(&shards)
    }

    /// Forward and backward of every shard on its device; the gradients summed on the main
    /// device (no update).
    pub fn gradients(&self, shards: &[Batch]) -> Result<DataParallelGrads, ModelError> {
        gradients_on(&self.trainer, &self.devices, shards)
    }
}

/// [`DataParallelTrainer::step_batch`] for a caller that keeps the trainer (a fit loop):
/// `batch` cut into one shard per device of `devices` (`devices[0]` the trainer's own),
/// gradients summed on the main device, one update.
pub fn step_batch_on(
    trainer: &mut Trainer,
    devices: &[Device],
    batch: &Batch,
) -> Result<LossParts, ModelError> {
    let shards = split_batch(batch, devices.len())?;
    let grads = gradients_on(trainer, devices, &shards)?;
    trainer.apply_gradients(grads.backbone, grads.rest);
    Ok(grads.parts)
}

/// [`DataParallelTrainer::gradients`] of `trainer` over `devices`.
fn gradients_on(
    trainer: &Trainer,
    devices: &[Device],
    shards: &[Batch],
) -> Result<DataParallelGrads, ModelError> {
    if shards.is_empty() || shards.len() > devices.len() {
        return Err(ModelError::Shape {
            what: "data-parallel shards",
            expected: format!("1 to {} (one per device at most)", devices.len()),
            got: shards.len().to_string(),
        });
    }
    let Some(model) = trainer.model().as_motdetr() else {
        return Err(ModelError::Config {
            field: "data-parallel devices",
            message: format!(
                "data-parallel training is MOT-DETR's only, not {}'s",
                trainer.model().kind()
            ),
        });
    };
    let needs_xyz = model.is_3d();
    for shard in shards {
        shard.check(needs_xyz)?;
    }
    let images: usize = shards.iter().map(|s| s.targets.len()).sum();
    let backbone_ids: Vec<ParamId> = model.backbones().flat_map(list_param_ids).collect();
    let loss = &trainer.train_config().loss;
    let iteration = trainer.iteration();

    let results: Vec<ShardResult> = thread::scope(|scope| {
        let handles: Vec<_> = shards
            .iter()
            .zip(devices)
            .map(|(shard, device)| {
                let weight = shard.targets.len() as f64 / images.max(1) as f64;
                let (model, shard, ids) = (model.clone(), shard.clone(), &backbone_ids);
                let device = device.clone();
                scope.spawn(move || shard_pass(model, &device, shard, loss, weight, ids, iteration))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            })
            .collect()
    });

    let main = &devices[0];
    let mut backbone = GradientsAccumulator::<MotDetr>::new();
    let mut rest = GradientsAccumulator::<MotDetr>::new();
    let mut parts = Vec::with_capacity(results.len());
    for (result, shard) in results.into_iter().zip(shards) {
        let (b, r, p) = result?;
        backbone.accumulate(model, b.to_device(main, model));
        rest.accumulate(model, r.to_device(main, model));
        parts.push((shard.targets.len() as f64 / images.max(1) as f64, p));
    }
    Ok(DataParallelGrads {
        backbone: backbone.grads(),
        rest: rest.grads(),
        parts: weighted_parts(&parts),
    })
}

/// Replica, forward, weighted loss and backward of one shard on `device`.
fn shard_pass(
    model: MotDetr,
    device: &Device,
    shard: Batch,
    loss: &LossConfig,
    weight: f64,
    backbone_ids: &[ParamId],
    iteration: usize,
) -> ShardResult {
    let replica = model.fork(device);
    let rgb = shard.rgb.to_device(device);
    let xyz = shard.xyz.map(|x| x.to_device(device));
    let out = replica.forward(rgb, xyz);
    let loss = loss.compute(&replica, &out, &shard.targets)?;
    if !loss.parts.total.is_finite() {
        return Err(ModelError::NonFinite {
            what: "training loss",
            index: iteration,
            value: loss.parts.total as f32,
        });
    }
    let mut grads = (loss.total * weight).backward();
    let backbone = GradientsParams::from_params(&mut grads, &replica, backbone_ids);
    let rest = GradientsParams::from_grads(grads, &replica);
    Ok((backbone, rest, loss.parts))
}

fn weighted_parts(parts: &[(f64, LossParts)]) -> LossParts {
    let mut sum = LossParts::default();
    for (w, p) in parts {
        sum.add_scaled(*w, p);
    }
    sum
}

/// Cuts `batch` along its first axis into `n` shards of `ceil(B / n)` or `floor(B / n)`
/// images (the first ones larger); fewer than `n` when `B < n`, none empty.
pub fn split_batch(batch: &Batch, n: usize) -> Result<Vec<Batch>, ModelError> {
    let b = batch.rgb.dims()[0];
    if n == 0 || b == 0 || batch.targets.len() != b {
        return Err(ModelError::Shape {
            what: "split_batch",
            expected: "B >= 1 images with B targets, n >= 1 shards".into(),
            got: format!("{b} images, {} targets, n = {n}", batch.targets.len()),
        });
    }
    let shards = n.min(b);
    let mut start = 0;
    Ok((0..shards)
        .map(|k| {
            let len = b / shards + usize::from(k < b % shards);
            let shard = Batch {
                rgb: batch.rgb.clone().narrow(0, start, len),
                xyz: batch.xyz.clone().map(|x| x.narrow(0, start, len)),
                targets: batch.targets[start..start + len].to_vec(),
            };
            start += len;
            shard
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::Backend;
    use crate::backend::testing::uniform;
    use crate::config::MotDetrConfig;
    use crate::loss::ImageTargets;
    use crate::loss::matcher::to_f32;
    use crate::train::TrainConfig;
    use burn::module::{ModuleVisitor, Param};
    use motdetr_geometry::BoxCxcywh;

    /// Four images, one box with a known identity each (so that every shard of two images
    /// holds half the boxes and identities: the case where sharding is exact).
    fn batch(device: &Device) -> Batch {
        let rgb = uniform([4, 3, 64, 64], 1, device);
        let boxes = [
            (0.3, 0.4, 0.2, 0.3),
            (0.6, 0.5, 0.3, 0.3),
            (0.5, 0.3, 0.25, 0.2),
            (0.4, 0.6, 0.2, 0.4),
        ];
        Batch {
            rgb,
            xyz: None,
            targets: boxes
                .iter()
                .enumerate()
                .map(|(i, &(cx, cy, w, h))| ImageTargets {
                    boxes: vec![BoxCxcywh::new(cx, cy, w, h)],
                    classes: vec![0],
                    ids: vec![Some(i % 2)],
                    id_classes: None,
                })
                .collect(),
        }
    }

    /// A fresh trainer of tiny-2d, its weights from a seed (not the backend's global RNG).
    fn trainer(device: &Device) -> Trainer {
        let cfg = MotDetrConfig::preset("tiny-2d")
            .unwrap()
            .with_num_ids(2)
            .with_dropout(0.0);
        let mut t = Trainer::new(
            cfg.clone(),
            TrainConfig::new().with_lr(1e-3),
            device.clone(),
        )
        .unwrap();
        *t.model_mut() = cfg.init_seeded(device, 2).into();
        t
    }

    /// Largest `|a - b|` over all parameters, relative to the largest `|a|`.
    struct GradDiff<'a> {
        a: &'a GradientsParams,
        b: &'a GradientsParams,
        worst: f32,
        scale: f32,
        count: usize,
    }
    impl ModuleVisitor for GradDiff<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            match (self.a.get::<D>(param.id), self.b.get::<D>(param.id)) {
                (Some(x), Some(y)) => {
                    self.count += 1;
                    for (p, q) in to_f32(x).iter().zip(to_f32(y)) {
                        self.worst = self.worst.max((p - q).abs());
                        self.scale = self.scale.max(p.abs());
                    }
                }
                (None, None) => {}
                _ => panic!("gradient present on one side only"),
            }
        }
    }

    struct Flatten(Vec<f32>);
    impl ModuleVisitor for Flatten {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0.extend(to_f32(param.val()));
        }
    }

    fn flat(model: &MotDetr) -> Vec<f32> {
        let mut f = Flatten(Vec::new());
        model.visit(&mut f);
        f.0
    }

    /// Two shards on flex + ndarray (two distinct CPU devices) and on flex listed twice give
    /// the gradients, loss and AdamW update of one step on the concatenated batch.
    #[test]
    fn data_parallel_step_equals_one_device_step_on_the_whole_batch() {
        let main = Backend::Flex.training_device().unwrap();
        let second = Backend::NdArray.training_device().unwrap();
        assert_ne!(main, second);
        assert_eq!(Device::flex(), Device::flex(), "flex has one device");
        let whole = batch(&main);
        let shards = split_batch(&whole, 2).unwrap();
        assert_eq!(shards[0].rgb.dims()[0], 2);
        assert_eq!(shards[1].targets, whole.targets[2..]);

        for devices in [vec![main.clone(), second], vec![main.clone(), main.clone()]] {
            let label = format!("{devices:?}");
            let mut single = trainer(&main);
            let mut dp_trainer = trainer(&main);
            *dp_trainer.model_mut() = single.model().clone();
            let mut dp = DataParallelTrainer::new(dp_trainer, devices).unwrap();

            // Gradients: the reference is Trainer::step's computation on the whole batch.
            let model = single.model().as_motdetr().unwrap();
            let out = model.forward(whole.rgb.clone(), None);
            let loss = TrainConfig::new()
                .loss
                .compute(model, &out, &whole.targets)
                .unwrap();
            let mut grads = loss.total.backward();
            let ids: Vec<_> = model.backbones().flat_map(list_param_ids).collect();
            let ref_backbone = GradientsParams::from_params(&mut grads, model, &ids);
            let ref_rest = GradientsParams::from_grads(grads, model);
            let g = dp.gradients(&shards).unwrap();
            assert!((g.parts.total - loss.parts.total).abs() < 1e-5, "{label}");
            for (a, b, what) in [
                (&ref_backbone, &g.backbone, "backbone"),
                (&ref_rest, &g.rest, "rest"),
            ] {
                let mut d = GradDiff {
                    a,
                    b,
                    worst: 0.0,
                    scale: 0.0,
                    count: 0,
                };
                model.visit(&mut d);
                assert!(d.count > 0 && d.count == a.len() && d.count == b.len());
                eprintln!(
                    "{label} {what}: {} grads, max |diff| {:.3e} (max |grad| {:.3e})",
                    d.count, d.worst, d.scale
                );
                assert!(d.worst <= 1e-4 * d.scale.max(1.0), "{label} {what}");
            }

            // Two steps: losses and parameters follow the one-device run.
            for step in 0..2 {
                let a = single.step(&whole).unwrap();
                let b = dp.step(&shards).unwrap();
                assert!(
                    (a.total - b.total).abs() < 1e-5,
                    "{label} step {step}: {a:?} vs {b:?}"
                );
                assert_eq!(dp.trainer().iteration(), step + 1);
            }
            let (p, q) = (
                flat(single.model().as_motdetr().unwrap()),
                flat(dp.trainer().model().as_motdetr().unwrap()),
            );
            let diffs: Vec<f32> = p.iter().zip(&q).map(|(x, y)| (x - y).abs()).collect();
            let worst = diffs.iter().copied().fold(0f32, f32::max);
            let off = diffs.iter().filter(|&&d| d > 1e-5).count();
            eprintln!(
                "{label}: after 2 steps max |param diff| {worst:.3e}, {off} of {} above 1e-5",
                diffs.len()
            );
            // AdamW moves a parameter by ~lr * m / (sqrt(v) + eps): where |g| is near eps (1e-8)
            // a gradient that differs by float rounding (measured above, ~1e-6) can change that
            // step by up to lr, and which elements those are depends on the CPU's SIMD path (CI
            // saw 8e-5 on one of ~10^4 elements). So: almost every parameter agrees to 1e-5,
            // and none differs by more than the two steps could move it (2 * lr each). A missed,
            // doubled or mis-scaled update moves nearly every element by ~lr and fails this.
            assert!(
                off * 1000 <= diffs.len(),
                "{label}: {off} parameters differ"
            );
            assert!(worst <= 2.0 * 2.0 * 1e-3, "{label}: {worst}");
        }
    }

    /// With unequal box counts the shards are not the whole batch (each normalises by its own
    /// boxes): the step's loss is the image-weighted mean of the shards' losses.
    #[test]
    fn unequal_shards_give_the_image_weighted_mean_of_shard_losses() {
        let main = Backend::Flex.training_device().unwrap();
        let nd = Backend::NdArray.training_device().unwrap();
        let mut whole = batch(&main);
        whole.targets[0]
            .boxes
            .push(BoxCxcywh::new(0.7, 0.7, 0.2, 0.2));
        whole.targets[0].classes.push(0);
        whole.targets[0].ids.push(None);
        // Shards of 1 and 3 images: weights 1/4 and 3/4.
        let shards = vec![
            Batch {
                rgb: whole.rgb.clone().narrow(0, 0, 1),
                xyz: None,
                targets: whole.targets[..1].to_vec(),
            },
            Batch {
                rgb: whole.rgb.clone().narrow(0, 1, 3),
                xyz: None,
                targets: whole.targets[1..].to_vec(),
            },
        ];
        let dp = DataParallelTrainer::new(trainer(&main), vec![main.clone(), nd]).unwrap();
        let model = dp.trainer().model().as_motdetr().unwrap();
        let loss = |b: &Batch| {
            let out = model.forward(b.rgb.clone(), None);
            let l = TrainConfig::new().loss.compute(model, &out, &b.targets);
            l.unwrap().parts
        };
        let (l0, l1, all) = (loss(&shards[0]), loss(&shards[1]), loss(&whole));
        let got = dp.gradients(&shards).unwrap().parts;
        for (g, a, b) in [(got.total, l0.total, l1.total), (got.l1, l0.l1, l1.l1)] {
            assert!(
                (g - (0.25 * a + 0.75 * b)).abs() < 1e-5,
                "{got:?} {l0:?} {l1:?}"
            );
        }
        // ... which is not the whole batch's L1 (5 boxes: 2 in the first shard).
        assert!((got.l1 - all.l1).abs() > 1e-4, "{got:?} vs {all:?}");
    }

    #[test]
    fn bad_device_lists_and_shards_are_rejected() {
        let main = Backend::Flex.training_device().unwrap();
        let nd = Backend::NdArray.training_device().unwrap();
        assert!(DataParallelTrainer::new(trainer(&main), vec![]).is_err());
        assert!(DataParallelTrainer::new(trainer(&main), vec![nd.clone()]).is_err());
        assert!(
            DataParallelTrainer::new(trainer(&main), vec![main.clone(), Device::flex()]).is_err()
        );
        let dp = DataParallelTrainer::new(trainer(&main), vec![main.clone(), nd]).unwrap();
        assert!(dp.gradients(&[]).is_err());
        let three = split_batch(&batch(&main), 3).unwrap();
        assert_eq!(
            three.iter().map(|s| s.targets.len()).collect::<Vec<_>>(),
            [2, 1, 1]
        );
        assert!(dp.gradients(&three).is_err());
    }
}

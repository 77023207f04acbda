//! MOT-DETR in Burn 0.22: the network, its loss and inference.
//!
//! * [`config`]: [`MotDetrConfig`] and the presets `paper-3d`, `paper-2d`, `tiny-3d`, `tiny-2d`;
//! * [`backbone`], [`frozen_bn`]: ResNet18/34/50 with frozen batch norm;
//! * [`position`], [`transformer`], [`heads`], [`motdetr`]: the rest of the network;
//! * [`loss`]: Hungarian matcher, detection + ID loss, uncertainty weighting;
//! * [`fairmot`]: the FairMOT network (ResNet + upsampling neck + anchor-free heads + re-ID),
//!   its targets, loss and decoding, the paper's 2D single-shot baseline;
//! * [`network`]: [`Network`] / [`NetworkConfig`], either network, as the trainer, the
//!   checkpoints and the detector hold it (a config records its kind);
//! * [`inference`]: [`Detector::detect`] for one frame (either network);
//! * [`params`]: parameter counts in PyTorch's convention;
//! * [`import`]: torchvision ImageNet weights; [`checkpoint`]: save / load;
//! * [`input`]: dataset views -> network inputs, augmentation, seeded multi-scale batches;
//! * [`fit`]: the epoch loop with validation mAP@0.5, best/last checkpoints, logs, resume;
//! * [`run_folder`]: a new run's folder and settings check, a new or resumed run's data;
//! * [`trained`]: [`TrainedModel`], a run's best checkpoint + normalisation for inference;
//! * [`train`]: AdamW step with the backbones at 0.1x lr, step decay, resumable checkpoints;
//! * [`data_parallel`]: the same step on several devices (Burn's multi-device mechanism);
//! * [`bench_case`]: the training-step benchmark cases shared with the PyTorch peer;
//! * [`backend`]: flex (default), ndarray, wgpu (feature `gpu`);
//! * flex-only inference kernels (`backbone::conv_bn`, `backbone::max_pool`, `attention`,
//!   sharing `flex_kernels`): the same results as Burn's ops, faster on a CPU (README,
//!   "Backends").
//!
//! The backend is chosen at run time through the `Device` (Burn 0.22 has no backend type
//! parameter); model code is backend-agnostic.

mod adamw;
mod attention;
mod attention_grad;
pub mod backbone;
pub mod backend;
pub mod bench_case;
pub mod checkpoint;
pub mod config;
pub mod data_parallel;
mod dropout;
pub mod error;
pub mod fairmot;
pub mod fit;
mod flex_kernels;
pub use flex_kernels::{set_training_kernels, training_kernels_enabled};
pub mod frozen_bn;
pub mod heads;
pub mod import;
pub mod inference;
pub mod input;
pub mod loss;
pub mod motdetr;
pub mod network;
pub mod params;
pub mod position;
pub mod query_selection;
pub mod run_folder;
pub mod train;
pub mod trained;
pub mod transformer;

pub use backend::{Backend, MAX_DEVICES, parse_devices};
/// Burn itself, so that callers (xtask) use exactly this crate's version and features.
pub use burn;
pub use config::{InputKind, MotDetrConfig, PRESETS, QuerySource};
pub use error::ModelError;
pub use inference::{Detection, Detector, ImageView};
pub use loss::{ImageTargets, LossConfig, LossOutput, LossParts};
pub use motdetr::{MotDetr, MotDetrOutput};
pub use network::{Network, NetworkConfig, NetworkKind};
pub use params::ParamCounts;
pub use trained::{LocatedDetection, MAX_INPUT_SCALE, TrainedModel, check_input_scale};

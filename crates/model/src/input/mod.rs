//! From the dataset format to network inputs: decoding views, augmentation, multi-scale
//! batches, and the inputs of one view for inference.
//!
//! * [`view`]: [`NetworkInput`] (inference), [`TrainingView`] + [`Identities`] (training);
//! * [`augment`]: pose noise, random crop with box clipping, colour jitter, resizing;
//! * [`batcher`]: seeded epochs, synthetic + real mixing with a repeat factor, batches.

pub mod augment;
pub mod batcher;
pub mod view;

pub use augment::{AugmentConfig, Sample};
pub use batcher::{TrainingSet, TrainingSource};
pub use view::{
    IdGroups, Identities, IdentityMode, InputNormalisation, NetworkInput, TrainingView,
    load_training_views, rgb_to_f32,
};

//! Training loss: Hungarian matching, DETR's detection loss, FairMOT's ID loss and the
//! uncertainty weighting of the two.

pub mod box_ops;
pub mod criterion;
pub mod matcher;
pub mod objectness;
pub mod targets;

pub use criterion::{LossConfig, LossOutput, LossParts};
pub use matcher::MatcherConfig;
pub use targets::ImageTargets;

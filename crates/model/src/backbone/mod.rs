//! ResNet backbones without the classifier: image -> stride-32 feature map.

pub mod blocks;
pub mod conv_bn;
mod conv_bn_grad;
pub mod max_pool;
pub mod resnet;
mod winograd;

pub use blocks::{BasicBlock, Bottleneck, Downsample, ResidualBlock};
pub use resnet::{BlockKind, ResNet, ResNetConfig, ResidualInit};

//! Helpers shared by the model crate's test binaries.

#[cfg(feature = "gpu")]
pub mod wgpu;

//! Pictures of MOT-DETR's results as PNG files: line plots ([`plot`]: training losses,
//! the training summary with validation mAP@0.5, HOTA against the localisation threshold
//! alpha) and box / track overlays on RGB views ([`overlay`]); with the `rerun` feature, a
//! tracking run as a Rerun recording over time in 3D ([`recording`]).
//!
//! Every function takes plain data (series of points, curves, an [`motdetr_data::RgbImage`]
//! and boxes) and a path, so the crate sits just above `data` and `geometry`: a program that
//! trains (`motdetr-model`), tracks (`motdetr-track`) or evaluates (`motdetr-eval`) draws
//! with it without depending on the others, and a program that wants only the numbers never
//! builds plotters. Files are written atomically; the same input gives the same bytes.

pub mod error;
pub mod overlay;
pub mod plot;
#[cfg(feature = "rerun")]
pub mod recording;

pub use error::VizError;
pub use overlay::{OverlayBox, draw_overlay, id_colour, write_overlay_png};
pub use plot::{PLOT_SIZE, TRAINING_SIZE, hota_alpha_png, loss_curves_png, training_png};

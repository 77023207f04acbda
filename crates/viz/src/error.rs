//! The crate's error type: what could not be drawn, recorded or written, naming the file.

use std::path::PathBuf;

/// A plot, overlay or recording that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// The input has nothing to draw or does not fit together (`what` is the plot, e.g.
    /// "loss plot", and the message says what is wrong).
    #[error("{what} {}: {message}", path.display())]
    Input {
        what: &'static str,
        path: PathBuf,
        message: String,
    },
    /// The embedded DejaVu Sans font could not be parsed (never with the shipped crate).
    #[error("the embedded DejaVu Sans font could not be parsed")]
    Font,
    /// plotters refused to draw (its message).
    #[error("drawing the plot: {0}")]
    Draw(String),
    /// The Rerun SDK could not write or read a recording (feature `rerun`; its message).
    #[error("recording {}: {message}", path.display())]
    Rerun { path: PathBuf, message: String },
    /// Encoding or writing the PNG failed.
    #[error("writing {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: motdetr_data::DataError,
    },
}

//! Errors of the model crate. Bad input (wrong shapes, missing XYZ, NaN, unreadable files)
//! is reported here instead of panicking inside Burn.

use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ModelError {
    #[error("unknown preset `{name}` (known: {known})")]
    UnknownPreset { name: String, known: String },
    #[error("invalid configuration: field `{field}`: {message}")]
    Config {
        field: &'static str,
        message: String,
    },
    #[error("{what}: expected shape {expected}, got {got}")]
    Shape {
        what: &'static str,
        expected: String,
        got: String,
    },
    #[error("this model takes RGB + XYZ input (variant {variant}) but no XYZ image was given")]
    MissingXyz { variant: &'static str },
    #[error("{what}: value {value} at index {index} is not finite")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f32,
    },
    #[error("{what}: image of {width} x {height} pixels is smaller than the minimum {min} x {min}")]
    TooSmall {
        what: &'static str,
        width: usize,
        height: usize,
        min: usize,
    },
    #[error("target {index} of image {image}: {message}")]
    Target {
        image: usize,
        index: usize,
        message: String,
    },
    #[error("weights {path}: {message}")]
    Weights { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: invalid JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("matching: {0}")]
    Assignment(#[from] motdetr_geometry::AssignmentError),
    #[error(transparent)]
    Data(#[from] motdetr_data::DataError),
    #[error("metrics: {0}")]
    Metrics(#[from] motdetr_metrics::MetricsError),
    #[error("{what}: {message}")]
    Input { what: String, message: String },
    /// A config (checkpoint or run) of one network read as the other's.
    #[error(
        "{}: holds a {found} network, not a {expected} one (its config records which); load \
         it where a {found} model is expected",
        path.display()
    )]
    NetworkKind {
        path: PathBuf,
        found: crate::network::NetworkKind,
        expected: crate::network::NetworkKind,
    },
    #[error("backend `{name}` is not available: {reason}")]
    Backend { name: String, reason: String },
}

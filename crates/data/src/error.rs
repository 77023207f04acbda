//! The data crate's error type: every variant names the file (and field or line) at fault.

use std::path::{Path, PathBuf};

/// Anything that can go wrong reading or writing a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// An I/O failure on `path` (missing file, permission, full disk).
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A JSON file that does not parse or does not match the schema.
    #[error("{}: invalid JSON: {source}", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// A PNG that cannot be decoded or encoded, or has the wrong pixel type.
    #[error("{}: PNG: {message}", path.display())]
    Png { path: PathBuf, message: String },
    /// A malformed PCD file; `field` is the header keyword or data field at fault.
    #[error("{}: PCD {field}: {message}", path.display())]
    Pcd {
        path: PathBuf,
        field: String,
        message: String,
    },
    /// A value that breaks the format's rules (wrong size, unknown id, duplicate name, ...).
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
    /// A dataset folder without its completion manifest: still being written, or the
    /// writer died before `finish()`.
    #[error(
        "{}: not a complete dataset: `{}` is missing (the writer did not finish, or this is not a dataset folder)",
        dir.display(),
        crate::manifest::MANIFEST_FILE
    )]
    Incomplete { dir: PathBuf },
}

impl DataError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub(crate) fn json(path: &Path, source: serde_json::Error) -> Self {
        Self::Json {
            path: path.to_path_buf(),
            source,
        }
    }
    pub(crate) fn png(path: &Path, message: impl std::fmt::Display) -> Self {
        Self::Png {
            path: path.to_path_buf(),
            message: message.to_string(),
        }
    }
    pub(crate) fn pcd(
        path: &Path,
        field: impl Into<String>,
        message: impl std::fmt::Display,
    ) -> Self {
        Self::Pcd {
            path: path.to_path_buf(),
            field: field.into(),
            message: message.to_string(),
        }
    }
    pub(crate) fn invalid(
        path: &Path,
        field: impl Into<String>,
        message: impl std::fmt::Display,
    ) -> Self {
        Self::Invalid {
            path: path.to_path_buf(),
            field: field.into(),
            message: message.to_string(),
        }
    }
}

pub type Result<T, E = DataError> = std::result::Result<T, E>;

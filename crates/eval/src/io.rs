//! Atomic text and JSON writes: a reader never sees half a file, and an interrupted run
//! leaves the old one.

use crate::EvalError;
use serde::Serialize;
use std::path::Path;

/// Writes `text` atomically (a temporary file renamed into place), creating the parent
/// folders.
pub fn write_text(path: &Path, text: &str) -> Result<(), EvalError> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| EvalError::io(parent, e))?;
    }
    motdetr_track::io::write_atomic(path, text.as_bytes()).map_err(|e| EvalError::io(path, e))
}

/// Pretty JSON with a final newline (NaN written as null), atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), EvalError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|source| EvalError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    text.push('\n');
    write_text(path, &text)
}

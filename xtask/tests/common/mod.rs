//! What the xtask CLI test binaries share.

use std::path::Path;

/// A test's own scratch folder (a fresh temporary folder, removed when dropped), usable
/// as a `Path`.
pub struct Tmp(tempfile::TempDir);

impl std::ops::Deref for Tmp {
    type Target = Path;
    fn deref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<Path> for Tmp {
    fn as_ref(&self) -> &Path {
        self.0.path()
    }
}

/// A fresh scratch folder named `motdetr-<binary>-<name>-…` in the system's temporary folder.
pub fn scratch(binary: &str, name: &str) -> Tmp {
    Tmp(tempfile::Builder::new()
        .prefix(&format!("motdetr-{binary}-{name}-"))
        .tempdir()
        .unwrap())
}

//! Atomic file writes: a reader never sees a half-written file.
//!
//! Every file of a dataset is written to `<path>.tmp` in the same folder and then renamed
//! over `<path>` (rename is atomic on one file system). A crash leaves at most a stray
//! `.tmp` file, never a truncated file under the real name.
//!
//! Durability: view files are not `fsync`ed (it made writing a dataset ~7x slower here:
//! 7.7 s vs 1.0 s for the sequence tests' 660 files); the COCO file and the manifest are
//! (`write_atomic_durable`). That protects against a killed writer, the failure that
//! matters; after a power cut a dataset should be regenerated.

use crate::error::{DataError, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// `<path>.tmp`.
pub fn temp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(".tmp");
    PathBuf::from(s)
}

/// Writes `bytes` to `path` atomically, creating missing parent folders.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_impl(path, false, |f| f.write_all(bytes))
}

/// [`write_atomic`], and the data is flushed to disk (`fsync`) before the rename.
pub fn write_atomic_durable(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_impl(path, true, |f| f.write_all(bytes))
}

/// Writes `path` atomically through `fill`, which gets a buffered writer on the temp file.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    write_atomic_impl(path, false, fill)
}

fn write_atomic_impl(
    path: &Path,
    durable: bool,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
    }
    let tmp = temp_path(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        if durable {
            file.sync_all()?;
        }
        Ok(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(DataError::io(&tmp, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// Reads a whole file, with the path in the error.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| DataError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces_without_leftovers() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a/b/c.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert!(!temp_path(&p).exists());
        let err = write_atomic_with(&p, |_| Err(std::io::Error::other("boom"))).unwrap_err();
        assert!(err.to_string().contains("c.txt.tmp"), "{err}");
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert!(!temp_path(&p).exists());
    }
}

//! Replacing a folder as a whole: the new content is built in a temporary sibling
//! ([`sibling`]) and swapped in at the end ([`replace_dir`]), so that the folder is at any
//! moment either the earlier content or the complete new one, and a failed or killed
//! writer leaves the earlier content where it was.
//!
//! Every sibling is named `.<name>.<what>` beside the folder: on the same file system (so
//! the renames are atomic) and hidden, in names no user picks.

use crate::error::{DataError, Result};
use std::path::{Path, PathBuf};

/// `<parent>/.<name>.<what>`: beside `out`, so that the final rename stays on one file
/// system.
pub fn sibling(out: &Path, what: &str) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dataset".into());
    out.with_file_name(format!(".{name}.{what}"))
}

/// Moves the finished `tmp` to `out`; an existing `out` is moved aside first (to
/// `.<name>.replaced`, where an earlier interrupted swap's leftover is removed) and removed
/// only once the new folder is in place. When the new folder cannot be moved in, the
/// earlier one is put back. The caller decides that `out` may be replaced.
pub fn replace_dir(tmp: &Path, out: &Path) -> Result<()> {
    if std::fs::symlink_metadata(out).is_ok() {
        let old = sibling(out, "replaced");
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| DataError::io(&old, e))?;
        }
        std::fs::rename(out, &old).map_err(|e| DataError::io(out, e))?;
        if let Err(e) = std::fs::rename(tmp, out) {
            // The earlier folder goes back, so that `out` stays as it was.
            let _ = std::fs::rename(&old, out);
            return Err(DataError::io(out, e));
        }
        std::fs::remove_dir_all(&old).map_err(|e| DataError::io(&old, e))?;
    } else {
        if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
        }
        std::fs::rename(tmp, out).map_err(|e| DataError::io(out, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn siblings_are_hidden_beside_the_folder() {
        assert_eq!(
            sibling(Path::new("a/b/out"), "writing"),
            Path::new("a/b/.out.writing")
        );
        assert_eq!(sibling(Path::new("out"), "x"), Path::new(".out.x"));
    }

    #[test]
    fn replaces_whole_or_creates() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("new/out");
        let tmp = dir.path().join("tmp");
        std::fs::create_dir(&tmp).unwrap();
        std::fs::write(tmp.join("a"), b"1").unwrap();
        replace_dir(&tmp, &out).unwrap();
        assert_eq!(std::fs::read(out.join("a")).unwrap(), b"1");
        std::fs::create_dir(&tmp).unwrap();
        std::fs::write(tmp.join("b"), b"2").unwrap();
        replace_dir(&tmp, &out).unwrap();
        assert!(!out.join("a").exists() && out.join("b").is_file());
        assert!(!tmp.exists() && !sibling(&out, "replaced").exists());
        // A missing new folder leaves the earlier one in place.
        assert!(replace_dir(&tmp, &out).is_err());
        assert!(out.join("b").is_file());
    }
}

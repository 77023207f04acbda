//! Replacing a folder as a whole: the new content is built in a temporary sibling
//! ([`sibling`]) and swapped in at the end ([`replace_dir`]), so that the folder is at any
//! moment either the earlier content or the complete new one, and a failed or killed
//! writer leaves the earlier content where it was.
//!
//! Every sibling is named `.<name>.<what>` beside the folder: on the same file system (so
//! the renames are atomic) and hidden, in names no user picks. Datasets (`generate`,
//! `import`) are written this way ([`checked_out`], [`write_dir`]): only an earlier dataset
//! is ever replaced.

use crate::error::{DataError, Result};
use crate::manifest::MANIFEST_FILE;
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

/// `out` as a new dataset is written to it: missing, empty, or (with `overwrite`) an
/// earlier dataset (it holds `dataset.json`) that neither is `source` nor holds it. Any
/// other non-empty folder is refused, with `overwrite` too, so that nothing but a dataset
/// is ever replaced. An existing `out` comes back canonical, so that its temporary sibling
/// is beside it even for `.` or `..`.
pub fn checked_out(out: &Path, overwrite: bool, source: Option<&Path>) -> Result<PathBuf> {
    if !out.exists() {
        if out.file_name().is_none() {
            return Err(DataError::invalid(out, "out", "names no folder"));
        }
        return Ok(out.to_path_buf());
    }
    if !out.is_dir() {
        return Err(DataError::invalid(out, "out", "exists and is not a folder"));
    }
    let canonical = |p: &Path| p.canonicalize().map_err(|e| DataError::io(p, e));
    let out_c = canonical(out)?;
    if let Some(from) = source
        && canonical(from)?.starts_with(&out_c)
    {
        return Err(DataError::invalid(
            out,
            "out",
            format!(
                "holds the source folder {}: the import would replace its own source",
                from.display()
            ),
        ));
    }
    if out_c.file_name().is_none() {
        return Err(DataError::invalid(out, "out", "is the file system's root"));
    }
    let non_empty = std::fs::read_dir(out).is_ok_and(|mut e| e.next().is_some());
    if non_empty && !overwrite {
        return Err(DataError::invalid(
            out,
            "out",
            "exists and is not empty (set overwrite to replace it when it is a dataset)",
        ));
    }
    if non_empty && !out.join(MANIFEST_FILE).is_file() {
        return Err(DataError::invalid(
            out,
            "out",
            format!(
                "is not a dataset (no {MANIFEST_FILE}): only a dataset is replaced, so that \
                 nothing else is lost; choose another folder"
            ),
        ));
    }
    Ok(out_c)
}

/// Writes the folder `out` (as [`checked_out`] gave it) through `write`, which gets the
/// temporary sibling `.<name>.<what>` to create and fill, and swaps it in whole at the end
/// ([`replace_dir`]). When `write` or the swap fails, the sibling is removed and `out` is
/// as it was; a killed writer leaves only the sibling, which the next run removes. An `out`
/// that [`checked_out`] found empty is checked again before the swap: files put into it
/// while the dataset was written are a user's, so it is then not replaced.
pub fn write_dir<T, E: From<DataError>>(
    out: &Path,
    what: &str,
    write: impl FnOnce(&Path) -> std::result::Result<T, E>,
) -> std::result::Result<T, E> {
    let tmp = sibling(out, what);
    if std::fs::symlink_metadata(&tmp).is_ok() {
        std::fs::remove_dir_all(&tmp).map_err(|e| DataError::io(&tmp, e))?;
    }
    let written = write(&tmp).and_then(|t| {
        let now_ours = !out.exists()
            || out.join(MANIFEST_FILE).is_file()
            || std::fs::read_dir(out).is_ok_and(|mut e| e.next().is_none());
        if !now_ours {
            return Err(E::from(DataError::invalid(
                out,
                "out",
                "was empty when the writing began and holds files now: not replaced, so they \
                 are kept (move them away and run again)",
            )));
        }
        replace_dir(&tmp, out).map(|()| t).map_err(E::from)
    });
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written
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

    #[test]
    fn only_an_earlier_dataset_is_replaced_and_a_failed_write_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        assert_eq!(checked_out(&out, false, None).unwrap(), out);
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("keep.txt"), b"mine").unwrap();
        for overwrite in [false, true] {
            let e = checked_out(&out, overwrite, None).unwrap_err().to_string();
            assert!(
                e.contains("not empty") || e.contains("not a dataset"),
                "{e}"
            );
        }
        std::fs::write(out.join(MANIFEST_FILE), b"{}").unwrap();
        assert!(checked_out(&out, false, None).is_err());
        let out_c = checked_out(&out, true, None).unwrap();
        // A write that fails leaves the earlier folder whole and no sibling.
        let e = write_dir(&out_c, "writing", |tmp| {
            std::fs::create_dir(tmp).unwrap();
            std::fs::write(tmp.join("half"), b"x").unwrap();
            Err::<(), _>(DataError::invalid(tmp, "view", "boom"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("boom"), "{e}");
        assert_eq!(std::fs::read(out.join("keep.txt")).unwrap(), b"mine");
        assert!(!sibling(&out_c, "writing").exists());
        // One that succeeds replaces it whole, past a killed run's leftover sibling.
        std::fs::create_dir(sibling(&out_c, "writing")).unwrap();
        std::fs::write(sibling(&out_c, "writing").join("stale"), b"x").unwrap();
        write_dir(&out_c, "writing", |tmp| {
            std::fs::create_dir(tmp).map_err(|e| DataError::io(tmp, e))
        })
        .unwrap();
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0);
        assert!(!sibling(&out_c, "writing").exists());
        // An empty folder that a user fills while the dataset is written is not replaced.
        let empty = checked_out(&out, false, None).unwrap();
        let e = write_dir(&empty, "writing", |tmp| {
            std::fs::create_dir(tmp).map_err(|e| DataError::io(tmp, e))?;
            std::fs::write(empty.join("notes.txt"), b"mine").map_err(|e| DataError::io(tmp, e))
        })
        .unwrap_err();
        assert!(e.to_string().contains("holds files now"), "{e}");
        assert_eq!(std::fs::read(out.join("notes.txt")).unwrap(), b"mine");
        assert!(!sibling(&empty, "writing").exists());
    }
}

//! Atomic file writes: a reader never sees half a file.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `<path>.tmp`, flushes it to disk, then renames it over
/// `path` (atomic on POSIX file systems). On error the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = tmp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes several files as one set: every `<path>.tmp` is written and flushed first, and
/// only then are they renamed over their paths, one after another. A run killed while
/// writing (the slow part) leaves the previous files complete and untouched; on error every
/// temporary file is removed.
pub fn write_all_atomic(files: &[(&Path, &[u8])]) -> std::io::Result<()> {
    replace_set(files, &[])
}

/// [`write_all_atomic`] that also removes `stale`, files of the old set the new one does not
/// have (a score of another map), after every temporary file is written and before the
/// renames: a run killed while writing leaves the old set whole, and one killed after never
/// leaves the new files beside a stale one. A missing stale file is fine; an error removing
/// one names it.
pub fn replace_set(files: &[(&Path, &[u8])], stale: &[&Path]) -> std::io::Result<()> {
    let written = (|| {
        for (path, bytes) in files {
            let mut f = std::fs::File::create(tmp_path(path))?;
            f.write_all(bytes)?;
            f.sync_all()?;
        }
        for path in stale {
            match std::fs::remove_file(path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(std::io::Error::new(
                        e.kind(),
                        format!("removing the old set's {}: {e}", path.display()),
                    ));
                }
                _ => {}
            }
        }
        for (path, _) in files {
            std::fs::rename(tmp_path(path), path)?;
        }
        Ok(())
    })();
    if written.is_err() {
        for (path, _) in files {
            let _ = std::fs::remove_file(tmp_path(path));
        }
    }
    written
}

/// The temporary file [`write_atomic`] writes beside `path` (a killed run may leave it).
pub fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".tmp");
    PathBuf::from(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces_without_leaving_tmp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert!(!dir.path().join("a.txt.tmp").exists());
        assert!(write_atomic(&dir.path().join("missing/dir/x"), b"x").is_err());
    }

    #[test]
    fn a_set_is_replaced_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        write_all_atomic(&[(&a, b"a1"), (&b, b"b1")]).unwrap();
        // The second file cannot be written: the first keeps its old bytes, no .tmp stays.
        let missing = dir.path().join("missing/b");
        assert!(write_all_atomic(&[(&a, b"a2"), (&missing, b"b2")]).is_err());
        assert_eq!(std::fs::read(&a).unwrap(), b"a1");
        assert_eq!(std::fs::read(&b).unwrap(), b"b1");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    /// The stale file goes with the renames, not before the new set is written: a failed
    /// write keeps it with the old set.
    #[test]
    fn a_stale_file_is_removed_with_the_set_and_kept_when_the_set_fails() {
        let dir = tempfile::tempdir().unwrap();
        let (a, stale) = (dir.path().join("a"), dir.path().join("score"));
        std::fs::write(&stale, b"old score").unwrap();
        let missing = dir.path().join("missing/b");
        assert!(replace_set(&[(&a, b"a2"), (&missing, b"b2")], &[&stale]).is_err());
        assert!(stale.is_file() && !a.exists());
        replace_set(&[(&a, b"a2")], &[&stale]).unwrap();
        assert!(!stale.exists());
        assert_eq!(std::fs::read(&a).unwrap(), b"a2");
        // Already gone is fine.
        replace_set(&[(&a, b"a3")], &[&stale]).unwrap();
    }
}

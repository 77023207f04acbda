//! An output folder that a program replaces as a whole without ever emptying a user's
//! folder (what `cargo xtask demo` writes into): the output is built in a temporary sibling
//! (`.<name>.<tmp_suffix>`), marked with the program's marker file from the start, and
//! only at the end swapped in for the output folder, which must be missing, empty, or an
//! earlier output (holding the marker). Any other folder is refused, so a mistyped `.` or
//! `~` cannot be emptied; with `overwrite` the new entries are moved into it one by one
//! instead, replacing only entries of the same names and leaving everything else (and no
//! marker) there. A folder that was empty when the run began is checked again before the
//! swap: files put there meanwhile are the user's, so it is then refused, and it is only
//! ever removed while empty. A temporary sibling left by a killed run holds the marker and
//! is removed by the next; one without it is not the program's and is refused.

use std::path::{Path, PathBuf};

/// Why an output folder was refused, or could not be built or swapped in.
#[derive(Debug, thiserror::Error)]
pub enum OutFolderError {
    /// The output path has no name to build a sibling from (`/`).
    #[error("{}: not a folder that can be replaced", dir.display())]
    NoName { dir: PathBuf },
    /// The output path is a file.
    #[error("{}: exists and is not a folder", dir.display())]
    NotAFolder { dir: PathBuf },
    /// A non-empty folder without the marker, and no `overwrite`: nothing was written.
    #[error("{}: not empty and not an earlier output (it has no {marker} file)", dir.display())]
    NotOurs { dir: PathBuf, marker: String },
    /// The output folder was empty when the run began and holds entries now (put there
    /// while the run was working): it is not replaced, so they are not removed with it.
    #[error(
        "{}: was empty when this run began but holds files now: not replaced, so they are \
         kept (move them away and run again)",
        dir.display()
    )]
    NoLongerEmpty { dir: PathBuf },
    /// The folder an empty output was moved aside to held entries once the new output was
    /// in place (put there in the moment between the check and the move): kept, not removed.
    #[error(
        "{}: the output folder, empty when checked, was moved here and holds files now; they \
         are kept there ({source})",
        path.display()
    )]
    KeptAside {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A temporary sibling (or the aside copy of an earlier output) that is not the program's.
    #[error(
        "{}: exists but is not this program's (no {marker} file); move it away",
        path.display()
    )]
    Foreign { path: PathBuf, marker: String },
    #[error("{what} {}: {source}", path.display())]
    Io {
        what: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Who owns an output folder: its marker file (name and text) and the suffix of the
/// temporary sibling it is built in.
#[derive(Debug, Clone, Copy)]
pub struct Owner<'a> {
    pub marker: &'a str,
    pub marker_text: &'a str,
    pub tmp_suffix: &'a str,
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> OutFolderError {
    let path = path.to_path_buf();
    move |source| OutFolderError::Io { what, path, source }
}

/// A scratch folder written in place rather than swapped in: `dir` is created, or accepted
/// when it is empty or holds the owner's marker, or with `overwrite` (someone else's folder
/// then does not become the owner's: no marker is written into it). Refused before
/// anything is written otherwise.
pub fn reuse(dir: &Path, owner: &Owner<'_>, overwrite: bool) -> Result<(), OutFolderError> {
    let marker = dir.join(owner.marker);
    let mut ours = true;
    if dir.exists() {
        if !dir.is_dir() {
            return Err(OutFolderError::NotAFolder {
                dir: dir.to_path_buf(),
            });
        }
        let empty = std::fs::read_dir(dir)
            .map_err(io("reading", dir))?
            .next()
            .is_none();
        ours = empty || marker.is_file();
        if !ours && !overwrite {
            return Err(OutFolderError::NotOurs {
                dir: dir.to_path_buf(),
                marker: owner.marker.to_string(),
            });
        }
    }
    std::fs::create_dir_all(dir).map_err(io("creating", dir))?;
    if ours {
        std::fs::write(&marker, owner.marker_text).map_err(io("writing", &marker))?;
    }
    Ok(())
}

/// An output folder being built; dropped before [`OutFolder::finish`], its temporary
/// folder is removed and the output is left as it was.
#[derive(Debug)]
pub struct OutFolder {
    out: PathBuf,
    tmp: PathBuf,
    marker: String,
    /// The output exists (empty or an earlier output) and is replaced at the end.
    replaces: bool,
    /// The output is an earlier output (not merely empty).
    earlier: bool,
    /// Someone else's folder with `overwrite`: entries are moved into it.
    merge: bool,
    created: bool,
    finished: bool,
}

impl OutFolder {
    /// Checks `out` before anything is written (see the module docs) and creates the
    /// temporary folder with the owner's marker file.
    pub fn create(out: &Path, owner: &Owner<'_>, overwrite: bool) -> Result<Self, OutFolderError> {
        let mut folder = Self::plan(out, owner, overwrite)?;
        std::fs::create_dir_all(&folder.tmp).map_err(io("creating", &folder.tmp))?;
        folder.created = true;
        let m = folder.tmp.join(owner.marker);
        std::fs::write(&m, owner.marker_text).map_err(io("writing", &m))?;
        Ok(folder)
    }

    /// [`OutFolder::create`] without creating anything: what `out` holds and where the
    /// output would be built.
    pub fn plan(out: &Path, owner: &Owner<'_>, overwrite: bool) -> Result<Self, OutFolderError> {
        let marker = owner.marker;
        // `.` or `..` have no file name to build a sibling from: work on the absolute path.
        let abs = if out.exists() {
            std::fs::canonicalize(out).map_err(io("resolving", out))?
        } else {
            std::path::absolute(out).map_err(io("resolving", out))?
        };
        let (Some(parent), Some(name)) = (abs.parent(), abs.file_name()) else {
            return Err(OutFolderError::NoName {
                dir: out.to_path_buf(),
            });
        };
        let earlier = abs.join(marker).is_file();
        let mut merge = false;
        let replaces = match std::fs::symlink_metadata(&abs) {
            Err(_) => false,
            Ok(m) if !m.is_dir() => {
                return Err(OutFolderError::NotAFolder {
                    dir: out.to_path_buf(),
                });
            }
            Ok(_) => {
                let empty = std::fs::read_dir(&abs)
                    .map_err(io("reading", out))?
                    .next()
                    .is_none();
                if !empty && !earlier && !overwrite {
                    return Err(OutFolderError::NotOurs {
                        dir: out.to_path_buf(),
                        marker: marker.to_string(),
                    });
                }
                merge = !empty && !earlier;
                !merge
            }
        };
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}", owner.tmp_suffix));
        let tmp = parent.join(tmp_name);
        if tmp.exists() {
            if !tmp.join(marker).is_file() {
                return Err(OutFolderError::Foreign {
                    path: tmp,
                    marker: marker.to_string(),
                });
            }
            std::fs::remove_dir_all(&tmp).map_err(io("removing the killed run's", &tmp))?;
        }
        Ok(Self {
            out: abs,
            tmp,
            marker: marker.to_string(),
            replaces,
            earlier,
            merge,
            created: false,
            finished: false,
        })
    }

    /// Where the output is built.
    pub fn work(&self) -> &Path {
        &self.tmp
    }

    /// The output folder (absolute).
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// The output folder holds an earlier output, replaced at the end.
    pub fn replaces_earlier(&self) -> bool {
        self.earlier
    }

    /// `path` under [`OutFolder::work`] as it is named once swapped in.
    pub fn final_path(&self, path: &Path) -> PathBuf {
        self.out.join(path.strip_prefix(&self.tmp).unwrap_or(path))
    }

    /// Swaps the finished output in: the old one (empty, or an earlier output) is renamed
    /// aside first and removed only once the new one is in place; into someone else's
    /// folder (with `overwrite`) each entry but the marker replaces the one of its name. An
    /// output that was empty when planned and holds files now is refused
    /// ([`OutFolderError::NoLongerEmpty`]), and is never removed with anything in it.
    pub fn finish(mut self) -> Result<(), OutFolderError> {
        if self.merge {
            self.merge_into()?;
        } else if self.replaces {
            // An output that was empty when planned is not the program's: whatever was put
            // there since is the user's, so it is checked again before the swap and, once
            // moved aside, removed only while still empty (`remove_dir`, not `remove_dir_all`).
            if !self.earlier && !is_empty(&self.out)? {
                return Err(OutFolderError::NoLongerEmpty {
                    dir: self.out.clone(),
                });
            }
            let mut old = self.tmp.clone().into_os_string();
            old.push("-old");
            let old = PathBuf::from(old);
            if old.exists() {
                if !old.join(&self.marker).is_file() && !is_empty(&old)? {
                    return Err(OutFolderError::Foreign {
                        path: old,
                        marker: self.marker.clone(),
                    });
                }
                std::fs::remove_dir_all(&old).map_err(io("removing", &old))?;
            }
            std::fs::rename(&self.out, &old)
                .map_err(io("moving the earlier output aside:", &self.out))?;
            std::fs::rename(&self.tmp, &self.out)
                .map_err(io("moving the new output to", &self.out))?;
            self.finished = true;
            if self.earlier {
                std::fs::remove_dir_all(&old).map_err(io("removing", &old))?;
            } else {
                std::fs::remove_dir(&old)
                    .map_err(|source| OutFolderError::KeptAside { path: old, source })?;
            }
        } else {
            std::fs::rename(&self.tmp, &self.out)
                .map_err(io("moving the new output to", &self.out))?;
        }
        self.finished = true;
        Ok(())
    }

    fn merge_into(&self) -> Result<(), OutFolderError> {
        let mut entries: Vec<_> = std::fs::read_dir(&self.tmp)
            .map_err(io("reading", &self.tmp))?
            .collect::<Result<_, _>>()
            .map_err(io("reading", &self.tmp))?;
        entries.sort_by_key(|e| e.file_name());
        for entry in entries {
            let name = entry.file_name();
            if name == self.marker.as_str() {
                continue;
            }
            let dest = self.out.join(&name);
            match std::fs::symlink_metadata(&dest) {
                Ok(m) if m.is_dir() => std::fs::remove_dir_all(&dest),
                Ok(_) => std::fs::remove_file(&dest),
                Err(_) => Ok(()),
            }
            .map_err(io("replacing", &dest))?;
            std::fs::rename(entry.path(), &dest).map_err(io("moving the new entry in:", &dest))?;
        }
        std::fs::remove_dir_all(&self.tmp).map_err(io("removing", &self.tmp))
    }
}

/// `dir` holds no entries.
fn is_empty(dir: &Path) -> Result<bool, OutFolderError> {
    Ok(std::fs::read_dir(dir)
        .map_err(io("reading", dir))?
        .next()
        .is_none())
}

impl Drop for OutFolder {
    fn drop(&mut self) {
        if self.created && !self.finished {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MARK: &str = ".test-out";
    const OWNER: Owner<'static> = Owner {
        marker: MARK,
        marker_text: "ours\n",
        tmp_suffix: "test-tmp",
    };

    fn build(out: &Path, overwrite: bool, file: &str) -> Result<(), OutFolderError> {
        let f = OutFolder::create(out, &OWNER, overwrite)?;
        std::fs::write(f.work().join(file), b"new").unwrap();
        f.finish()
    }

    #[test]
    fn only_missing_empty_or_own_folders_are_replaced() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        build(&out, false, "a.txt").unwrap();
        assert!(out.join(MARK).is_file() && out.join("a.txt").is_file());
        // An earlier output is replaced as a whole.
        let f = OutFolder::plan(&out, &OWNER, false).unwrap();
        assert!(f.replaces_earlier());
        build(&out, false, "b.txt").unwrap();
        assert!(!out.join("a.txt").exists() && out.join("b.txt").is_file());
        // A user's folder is refused and left alone; with overwrite it is merged into.
        let user = tmp.path().join("user");
        std::fs::create_dir(&user).unwrap();
        std::fs::write(user.join("mine.txt"), b"mine").unwrap();
        std::fs::write(user.join("b.txt"), b"old").unwrap();
        let e = build(&user, false, "b.txt").unwrap_err();
        assert!(matches!(e, OutFolderError::NotOurs { .. }), "{e}");
        assert_eq!(std::fs::read(user.join("b.txt")).unwrap(), b"old");
        build(&user, true, "b.txt").unwrap();
        assert_eq!(std::fs::read(user.join("b.txt")).unwrap(), b"new");
        assert_eq!(std::fs::read(user.join("mine.txt")).unwrap(), b"mine");
        assert!(
            !user.join(MARK).exists(),
            "a user's folder does not become ours"
        );
        // A file is refused.
        let file = user.join("mine.txt");
        assert!(matches!(
            OutFolder::plan(&file, &OWNER, true),
            Err(OutFolderError::NotAFolder { .. })
        ));
    }

    /// A folder empty when planned is not the program's: files put there while the output
    /// was being built are kept, and the output is not swapped in over them.
    #[test]
    fn files_put_into_an_empty_output_while_building_are_kept() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let f = OutFolder::create(&out, &OWNER, false).unwrap();
        std::fs::write(f.work().join("a.txt"), b"new").unwrap();
        std::fs::write(out.join("mine.txt"), b"mine").unwrap();
        let e = f.finish().unwrap_err();
        assert!(matches!(e, OutFolderError::NoLongerEmpty { .. }), "{e}");
        assert!(e.to_string().contains("holds files now"), "{e}");
        assert_eq!(std::fs::read(out.join("mine.txt")).unwrap(), b"mine");
        assert!(!out.join("a.txt").exists() && !out.join(MARK).exists());
        // Still empty at the end: replaced as before, nothing left aside.
        std::fs::remove_file(out.join("mine.txt")).unwrap();
        build(&out, false, "a.txt").unwrap();
        assert!(out.join("a.txt").is_file() && out.join(MARK).is_file());
        let names: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["out"]);
    }

    #[test]
    fn a_scratch_folder_is_reused_only_when_it_is_ours_or_asked_for() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("scratch");
        reuse(&dir, &OWNER, false).unwrap();
        assert!(dir.join(MARK).is_file());
        std::fs::write(dir.join("x"), b"").unwrap();
        reuse(&dir, &OWNER, false).unwrap();
        let user = tmp.path().join("user");
        std::fs::create_dir(&user).unwrap();
        std::fs::write(user.join("mine"), b"").unwrap();
        let e = reuse(&user, &OWNER, false).unwrap_err();
        assert!(matches!(e, OutFolderError::NotOurs { .. }), "{e}");
        reuse(&user, &OWNER, true).unwrap();
        assert!(!user.join(MARK).exists());
        assert!(matches!(
            reuse(&user.join("mine"), &OWNER, true),
            Err(OutFolderError::NotAFolder { .. })
        ));
    }

    #[test]
    fn a_dropped_build_leaves_the_output_and_a_killed_ones_folder_is_removed() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        build(&out, false, "a.txt").unwrap();
        let f = OutFolder::create(&out, &OWNER, false).unwrap();
        let work = f.work().to_path_buf();
        assert_eq!(
            work,
            tmp.path().canonicalize().unwrap().join(".out.test-tmp")
        );
        assert_eq!(f.final_path(&work.join("x/y.png")), f.out().join("x/y.png"));
        drop(f);
        assert!(!work.exists() && out.join("a.txt").is_file());
        // A temporary folder left behind with the marker is removed; without it, refused.
        std::fs::create_dir_all(&work).unwrap();
        std::fs::write(work.join(MARK), b"").unwrap();
        build(&out, false, "b.txt").unwrap();
        std::fs::create_dir_all(&work).unwrap();
        let e = OutFolder::plan(&out, &OWNER, false).unwrap_err();
        assert!(matches!(e, OutFolderError::Foreign { .. }), "{e}");
    }
}

//! Shared helpers for the workspace's integration tests.

use std::path::{Path, PathBuf};

/// The workspace root (the folder holding the top-level `Cargo.toml`).
///
/// Read from `cargo test`'s run-time `CARGO_MANIFEST_DIR` first: a test binary reused from a
/// shared target directory may have been compiled in another checkout, whose path the
/// compile-time value would still name.
pub fn workspace_root() -> PathBuf {
    manifest_dir()
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// This crate's folder (`tests/`), run-time value first (see [`workspace_root`]).
fn manifest_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

/// The metric reference cases committed with the repository: `tests/data/oracle`
/// (TrackEval's and pycocotools' numbers; conventions in its `README.md`).
pub fn vendored_oracle_dir() -> PathBuf {
    manifest_dir().join("data/oracle")
}

/// Every folder of reference cases to check: the committed copy, then the folder named by
/// `$MOTDETR_ORACLE` when it is set (further cases in the same layout, e.g. a checkout of
/// the shared reference folder). Each must exist: a missing folder panics, so a test never
/// passes without having checked anything.
pub fn oracle_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![vendored_oracle_dir()];
    if let Some(extra) = std::env::var_os("MOTDETR_ORACLE") {
        dirs.push(PathBuf::from(extra));
    }
    for d in &dirs {
        assert!(
            d.is_dir(),
            "oracle folder {} is missing (the committed cases live in tests/data/oracle; \
             MOTDETR_ORACLE names an extra folder)",
            d.display()
        );
    }
    dirs
}

/// The case folders of `<oracle>/<kind>`, sorted: every sub-folder (discovered, so added
/// cases run too). Panics when `<oracle>/<kind>` is missing or holds no case, when one of
/// `names` is not among them (a case removed or renamed), or when a case lacks one of
/// `required` (for example `expected.json`): a case without its inputs or expected values is
/// an error, not a case to skip.
pub fn case_dirs(oracle: &Path, kind: &str, names: &[&str], required: &[&str]) -> Vec<PathBuf> {
    let root = oracle.join(kind);
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap_or_else(|e| panic!("oracle case folder {}: {e}", root.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    assert!(!dirs.is_empty(), "no case under {}", root.display());
    for name in names {
        assert!(
            root.join(name).is_dir(),
            "oracle case {} is missing",
            root.join(name).display()
        );
    }
    for d in &dirs {
        for file in required {
            assert!(
                d.join(file).is_file(),
                "oracle case {} has no {file}",
                d.display()
            );
        }
    }
    dirs
}

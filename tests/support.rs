//! Shared helpers for the workspace's integration tests.

use std::path::PathBuf;

/// The workspace root (the folder holding the top-level `Cargo.toml`).
///
/// Read from `cargo test`'s run-time `CARGO_MANIFEST_DIR` first: a test binary reused from a
/// shared target directory may have been compiled in another checkout, whose path the
/// compile-time value would still name.
pub fn workspace_root() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// Where the metric reference cases live: `$MOTDETR_ORACLE`, else `../shared/oracle`
/// beside the checkout. Returns `None` when neither exists, so a user's fresh
/// clone without the shared folder still runs the rest of the suite; under CI
/// (`CI` set) a missing oracle is an error instead of a silent skip.
pub fn oracle_dir() -> Option<PathBuf> {
    let p = match std::env::var_os("MOTDETR_ORACLE") {
        Some(p) => PathBuf::from(p),
        None => workspace_root().join("../shared/oracle"),
    };
    if p.is_dir() {
        Some(p)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "oracle folder {} is missing (CI is set, so this is an error)",
            p.display()
        );
    } else {
        eprintln!(
            "warning: oracle folder {} not found; set MOTDETR_ORACLE to run the oracle tests",
            p.display()
        );
        None
    }
}

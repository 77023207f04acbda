//! What the xtask CLI test binaries share.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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

/// The repository root (the CLI runs from there, as `cargo xtask` does).
#[allow(dead_code)] // not every test binary runs the CLI through these helpers
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Runs the release `xtask` binary with `args` at 2 threads.
#[allow(dead_code)]
pub fn xtask<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(root())
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .expect("xtask binary runs")
}

/// Asserts that the command succeeded (showing its output otherwise); returns its stdout.
#[allow(dead_code)]
pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "xtask failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

//! `cargo xtask gpu-check [--out FILE] [--runs N] [--allow-cpu-adapter]`: builds and runs
//! the GPU check (`crates/model/examples/gpu_check.rs`: flex-vs-GPU agreement, paper-3d /
//! paper-2d FPS at 960 x 540, the paper-3d training step) in the `gpu-check` profile, which
//! keeps the wgpu build inside the check's 10-minute budget (Cargo.toml). Without a GPU the
//! check exits with status 3 and says why.

use std::process::Command;
use std::time::Instant;

use anyhow::Context;

#[derive(clap::Args)]
pub struct Args {
    /// JSON report to write (atomically).
    #[arg(long, default_value = "gpu-check.json")]
    pub out: std::path::PathBuf,
    /// Timed runs per figure (median).
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Run on a software adapter (lavapipe) too: for testing the check, not for its numbers.
    #[arg(long)]
    pub allow_cpu_adapter: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.runs > 0, "--runs must be at least 1");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args([
        "run",
        "--profile",
        "gpu-check",
        "-p",
        "motdetr-model",
        "--features",
        "gpu",
        "--example",
        "gpu_check",
        "--",
        "--runs",
        &args.runs.to_string(),
        "--out",
    ])
    .arg(&args.out);
    if args.allow_cpu_adapter {
        cmd.arg("--allow-cpu-adapter");
    }
    let start = Instant::now();
    let status = cmd.status().context("starting cargo for the GPU check")?;
    eprintln!(
        "gpu-check: build and check took {:.0} s",
        start.elapsed().as_secs_f64()
    );
    match status.code() {
        Some(0) => Ok(()),
        Some(code) => std::process::exit(code),
        None => anyhow::bail!("the GPU check was killed by a signal"),
    }
}

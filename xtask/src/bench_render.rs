//! `cargo xtask bench-render`: milliseconds per RGB-D view of the synth renderer, against
//! Open3D's `RaycastingScene` casting the same scene (exported as PLY) from the same
//! cameras, in the same run: flags over `motdetr_synth::render_bench`, which measures.
//!
//! ```text
//! cargo xtask bench-render [--seed S] [--views N] [--reps R] [--threads 2]
//!                          [--width 960 --height 540] [--python python3]
//!                          [--out DIR]
//! ```
//! The rows and the peer are described in `motdetr_synth::render_bench`. Open3D's threads
//! are not limited (TBB takes every core): run on a machine with `--threads` cores, as the
//! 2-core development machines are.

use std::path::{Path, PathBuf};

use motdetr_eval::out_folder::{Owner, reuse};
use motdetr_synth::render_bench::{RenderBench, RenderBenchConfig, RenderBenchError};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Random 5-DoF views to time.
    #[arg(long, default_value_t = 5)]
    pub views: usize,
    /// Timed repetitions per view.
    #[arg(long, default_value_t = 5)]
    pub reps: usize,
    /// Renderer threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    #[arg(long, default_value_t = 960)]
    pub width: u32,
    #[arg(long, default_value_t = 540)]
    pub height: u32,
    /// Extra plants in the scene (at most 20, as `generate`).
    #[arg(long, default_value_t = 3)]
    pub background_plants: usize,
    /// Python with open3d and numpy: a program found on PATH or a path (for example a
    /// venv's, `python3 -m venv "$VENV" && "$VENV/bin/pip" install open3d`, then
    /// `--python "$VENV/bin/python"`); the Open3D rows are skipped when it fails.
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// Scratch folder for the mesh, cameras and Open3D depth maps: created, or reused when
    /// it is empty or an earlier bench-render's (it holds the marker file
    /// `.motdetr-bench-render`); any other folder is refused unless `--overwrite` is given.
    #[arg(long, default_value = "target/bench-render")]
    pub out: PathBuf,
    /// Write the scratch files into a non-empty `--out` that is not an earlier
    /// bench-render's, replacing files of the same names (scene.ply, cameras.json, ...).
    #[arg(long)]
    pub overwrite: bool,
}

/// Marks a folder as bench-render's scratch folder, which a later run may write into.
const MARKER: &str = ".motdetr-bench-render";

/// The scratch folder's owner (`motdetr_eval::out_folder::reuse`).
const OWNER: Owner<'static> = Owner {
    marker: MARKER,
    marker_text: "Scratch folder of `cargo xtask bench-render`, which rewrites its files.\n",
    tmp_suffix: "bench-render-tmp",
};

/// Creates `out`, or accepts it when it is empty, an earlier bench-render's or
/// `overwrite` is set; refuses any other folder before anything is written.
fn prepare_out(out: &Path, overwrite: bool) -> anyhow::Result<()> {
    reuse(out, &OWNER, overwrite).map_err(|e| {
        crate::out_folder_error(e, out, "bench-render", "write the scratch files into it")
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = RenderBenchConfig {
        seed: args.seed,
        views: args.views,
        reps: args.reps,
        threads: args.threads,
        width: args.width,
        height: args.height,
        background_plants: args.background_plants,
    };
    // Checked before the scratch folder is touched, in the flags' words.
    config.validate().map_err(|e| {
        let flags = |field: &str| {
            let flags: Vec<String> = field.split(" x ").map(crate::field_flag).collect();
            flags.join(" x ")
        };
        match e {
            RenderBenchError::Config { field } => {
                anyhow::anyhow!("{} must be at least 1", flags(field))
            }
            RenderBenchError::TooLarge { field, message } => {
                anyhow::anyhow!("{}: {message}", flags(field))
            }
            e => e.into(),
        }
    })?;
    prepare_out(&args.out, args.overwrite)?;
    let bench = RenderBench::measure(&config)?;
    let inputs = bench.write_open3d_inputs(&args.out)?;
    let peer = bench.run_open3d(&args.python, &inputs);
    print!("{}", bench.report(&inputs, &peer));
    Ok(())
}

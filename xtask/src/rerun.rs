//! `--rerun` of `track`, `eval` and `demo`: a Rerun recording of the run (flags over
//! `motdetr_eval::recording`). The flags exist in every build so that `--help` shows them;
//! without the `rerun` feature (off by default: the Rerun SDK is 175 more crates)
//! they stop the command before any work with an error saying how to build it.
//!
//! * `track --rerun FILE.rrd`: the tracker over the detections file.
//! * `eval --rerun FILE.rrd [--rerun-sequence NAME] [--rerun-row K]`: table row K (0, the
//!   first: MOT-DETR on the first detections set) replayed online over the named drawn
//!   sequence (default the first drawn); `--rerun-sequence all` makes `--rerun` a folder
//!   with one `<experiment>-rep<k>-<sequence>.rrd` per drawn sequence.
//! * `demo --rerun FILE.rrd`: MOT-DETR's row over the demo's sequence.

use std::path::{Path, PathBuf};

/// The build command that has the recordings.
#[cfg(not(feature = "rerun"))]
const BUILD_WITH: &str = "cargo run --release -p xtask --features rerun -- <command> ...";

/// `eval`'s and `demo`'s recording flags.
#[derive(clap::Args, Debug, Clone)]
pub struct RerunArgs {
    /// Write a Rerun recording of a tracking run (open it with `rerun FILE.rrd` after
    /// `pip install rerun-sdk==0.36.*`): a table row replayed view by view with images,
    /// cloud, boxes, 3D tracks, map, ground truth and identity switches. Needs a build with
    /// `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    /// eval: the drawn sequence to record, by name (as in the TrackEval folders), or `all`
    /// for one recording per drawn sequence into the folder --rerun [default: the first
    /// sequence drawn].
    #[arg(long, requires = "rerun")]
    pub rerun_sequence: Option<String>,
    /// The table row to record: 0 is the first (MOT-DETR on the first detections set),
    /// then in the table's order.
    #[arg(long, default_value_t = 0, requires = "rerun")]
    pub rerun_row: usize,
    /// Record one in this many points of each view's cloud (0: no cloud); 1 makes files
    /// of about 2 MB per 480 x 270 frame.
    #[arg(long, default_value_t = 4, requires = "rerun")]
    pub rerun_cloud_every: usize,
}

impl RerunArgs {
    /// One recording per drawn sequence (`--rerun-sequence all`).
    pub fn all(&self) -> bool {
        self.rerun_sequence.as_deref() == Some("all")
    }
}

/// Refuses `--rerun` before any work: without the feature, or a path that cannot be written
/// (a missing folder; a folder where a file is wanted).
pub fn check(path: Option<&Path>, folder: bool) -> anyhow::Result<()> {
    let Some(path) = path else {
        return Ok(());
    };
    #[cfg(not(feature = "rerun"))]
    {
        let _ = folder;
        anyhow::bail!(
            "--rerun {}: this xtask was built without the `rerun` feature (the Rerun SDK); \
             build it with `--features rerun`: {BUILD_WITH}",
            path.display()
        );
    }
    #[cfg(feature = "rerun")]
    {
        if folder {
            if path.exists() && !path.is_dir() {
                anyhow::bail!(
                    "--rerun {} with --rerun-sequence all: exists and is not a folder",
                    path.display()
                );
            }
            return Ok(());
        }
        motdetr_viz::recording::check_path(path).map_err(|e| anyhow::anyhow!("--rerun: {e}"))
    }
}

/// The lines a finished recording prints.
#[cfg(feature = "rerun")]
pub fn wrote(w: &motdetr_viz::recording::RecordingWritten) -> String {
    format!(
        "wrote {} ({} frames, {} identity switches; open it with `rerun {}`)",
        w.path.display(),
        w.frames,
        w.id_switches,
        w.path.display()
    )
}

/// `eval`'s and `demo`'s recordings of `report` (see the module docs); prints each file.
#[cfg(feature = "rerun")]
pub fn record_report(
    report: &motdetr_eval::Report,
    options: &motdetr_eval::Options,
    args: &RerunArgs,
) -> anyhow::Result<()> {
    use motdetr_eval::recording::{find_sequence, record_sequence, record_sequences};
    let Some(path) = &args.rerun else {
        return Ok(());
    };
    if args.all() {
        record_sequences(
            report,
            options,
            args.rerun_row,
            path,
            args.rerun_cloud_every,
            &mut |w| println!("{}", wrote(w)),
        )
        .map_err(row_error)?;
    } else {
        let seq = find_sequence(report, args.rerun_sequence.as_deref()).map_err(row_error)?;
        let w = record_sequence(
            report,
            options,
            args.rerun_row,
            seq,
            path,
            args.rerun_cloud_every,
        )
        .map_err(row_error)?;
        println!("{}", wrote(&w));
    }
    Ok(())
}

/// The library's `method` / `sequence` fields are the `--rerun-row` / `--rerun-sequence`
/// flags here.
#[cfg(feature = "rerun")]
fn row_error(e: motdetr_eval::EvalError) -> anyhow::Error {
    match e {
        motdetr_eval::EvalError::Option { .. } => anyhow::anyhow!(e.render(&|f| match f {
            "method" => "--rerun-row".to_string(),
            "sequence" => "--rerun-sequence".to_string(),
            other => crate::eval::flag(other),
        })),
        other => crate::eval::cli_error(other),
    }
}

/// Without the feature, nothing is recorded ([`check`] refused `--rerun` already).
#[cfg(not(feature = "rerun"))]
pub fn record_report(
    _: &motdetr_eval::Report,
    _: &motdetr_eval::Options,
    _: &RerunArgs,
) -> anyhow::Result<()> {
    Ok(())
}

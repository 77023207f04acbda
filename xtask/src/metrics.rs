//! `cargo xtask metrics --gt GT --tracker TR [--num-frames N] [--table]`: HOTA,
//! CLEAR MOT, Identity and counts, TrackEval-exact.
//!
//! `GT` and `TR` are two MOTChallenge files (one sequence, named after the GT
//! file's stem) or two folders in TrackEval's MOTChallenge layout:
//! `GT/<seq>/gt/gt.txt` (+ optional `GT/<seq>/seqinfo.ini` with `seqLength`) and
//! `TR/<seq>.txt`. A GT sequence without a tracker file is an error.
//!
//! Prints one JSON object, names and conventions as the oracle's `expected.json`
//! (fractions, not percentages):
//! `{"combined": {...}, "per_alpha": {...}, "sequences": {"<seq>": {"metrics": {...}, "per_alpha": {...}}}}`;
//! `combined` is TrackEval's COMBINED (not the mean of the sequences). With
//! `--table`, a human-readable table instead.

use std::io::Write;
use std::path::PathBuf;

use motdetr_metrics::layout;
use motdetr_metrics::motchallenge::MAX_FRAMES;

#[derive(clap::Args)]
pub struct Args {
    /// Ground truth: a MOTChallenge file, or a folder `GT/<seq>/gt/gt.txt`.
    #[arg(long)]
    pub gt: PathBuf,
    /// Tracker output: a MOTChallenge file, or a folder `TR/<seq>.txt`.
    #[arg(long)]
    pub tracker: PathBuf,
    /// Sequence length for sequences without a `seqinfo.ini` (default: the last
    /// frame holding a GT or tracker box). Only `CLR_Frames` and `FP_per_frame`
    /// depend on it; a box after it is an error. At most 1000000 (as frame numbers and
    /// `seqLength`: the metrics lay a sequence out frame by frame).
    #[arg(long)]
    pub num_frames: Option<usize>,
    /// Print a human-readable table instead of JSON.
    #[arg(long)]
    pub table: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(n) = args.num_frames.filter(|&n| n > MAX_FRAMES) {
        anyhow::bail!(
            "--num-frames {n} is above the largest supported sequence length {MAX_FRAMES}"
        );
    }
    let evaluation = layout::evaluate_paths(&args.gt, &args.tracker, args.num_frames)?;
    if args.gt.is_dir() {
        for path in layout::unmatched_tracker_files(&args.gt, &args.tracker) {
            eprintln!(
                "warning: {}: {} has no such sequence (no {}/gt/gt.txt): not scored",
                path.display(),
                args.gt.display(),
                path.file_stem().unwrap_or_default().to_string_lossy()
            );
        }
    }
    let text = if args.table {
        evaluation.table()
    } else {
        serde_json::to_string_pretty(&evaluation.to_json())? + "\n"
    };
    // `print!` panics when the reader goes away (`| head`); a closed pipe is not an error here.
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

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

use motdetr_metrics::layout::{self, Evaluation};
use motdetr_metrics::mot::{INTEGER_METRICS, MotResult};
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
        table(&evaluation)
    } else {
        serde_json::to_string_pretty(&evaluation.to_json())? + "\n"
    };
    // `print!` panics when the reader goes away (`| head`); a closed pipe is not an error here.
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// Columns of the table: TrackEval's summary metrics.
const COLUMNS: &[&str] = &[
    "HOTA", "DetA", "AssA", "LocA", "MOTA", "MOTP", "IDF1", "IDSW", "Frag", "MT", "ML", "CLR_FP",
    "CLR_FN", "IDs", "GT_IDs",
];

/// One row per sequence and a COMBINED row; fractions shown as percentages.
fn table(evaluation: &Evaluation) -> String {
    let name_width = evaluation
        .sequences
        .iter()
        .map(|(n, _)| n.len())
        .chain(["COMBINED".len(), "sequence".len()])
        .max()
        .unwrap_or(8);
    let mut out = format!("{:<name_width$}", "sequence");
    for c in COLUMNS {
        out.push_str(&format!(" {c:>8}"));
    }
    out.push('\n');
    let mut row = |name: &str, r: &MotResult| {
        let m = r.metrics();
        out.push_str(&format!("{name:<name_width$}"));
        for c in COLUMNS {
            let v = m[*c];
            if INTEGER_METRICS.contains(c) {
                out.push_str(&format!(" {v:>8}"));
            } else {
                out.push_str(&format!(" {:>8.3}", 100.0 * v));
            }
        }
        out.push('\n');
    };
    for (name, r) in &evaluation.sequences {
        row(name, r);
    }
    row("COMBINED", &evaluation.combined);
    out.push_str(
        "(HOTA..IDF1 in %; COMBINED is TrackEval's combination, not the mean of the rows)\n",
    );
    out
}

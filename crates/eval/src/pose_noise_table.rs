//! `pose_noise.md` / `pose_noise.csv`: the paper's Table 6. For every experiment, method
//! and noise level `T_noise`, the change of each metric against the clean run on the same
//! sequences (mean over repetitions, noisy minus clean, display units as in table.md),
//! marked `*` when a two-sided Welch t-test between the two sets of repetitions gives
//! p < 0.05.
//!
//! From detections files the noise moves the detections' 3D positions only (see
//! `noise.rs`), so the appearance-only MOT-DETR rows change in their map columns alone.

use crate::Method;
use crate::columns::{COLUMNS, ExperimentResults, mean_sd, samples};
use crate::table::{csv_field, csv_number};
use motdetr_metrics::stats::{PAPER_ALPHA, welch_t_test};
use std::fmt::Write as _;

/// Renders the Markdown and CSV texts; `noisy[k]` holds level `levels[k]`, experiments in
/// the order of `clean`. `network_rerun`: the noisy levels were detected by the network from
/// noisy inputs, rather than made by moving clean detections' positions.
pub fn render(
    clean: &[ExperimentResults],
    levels: &[f64],
    noisy: &[Vec<ExperimentResults>],
    methods: &[Method],
    network_rerun: bool,
) -> (String, String) {
    let mut md = String::from("# Effect of camera pose noise (the paper's Table 6)\n\n");
    md.push_str(
        "Δ = mean over the repetitions with noise minus without, on the same sequences, in the \
         units of table.md; `*`: significant (Welch t-test, p = 0.05). ",
    );
    md.push_str(if network_rerun {
        "The network ran again on every view with the noisy camera pose (noisy XYZ input, \
         positions from the noisy cloud), as in the paper.\n\n"
    } else {
        "Noise moves the detections' 3D positions as the noisy camera pose would (the network \
         is not re-run: detections files), so only position-using trackers and the maps can \
         change.\n\n"
    });
    md.push_str("| Experiment | Method | T_noise |");
    for c in &COLUMNS {
        let _ = write!(md, " Δ {} |", c.header);
    }
    md.push_str("\n|---|---|---:|");
    md.push_str(&"---:|".repeat(COLUMNS.len()));
    md.push('\n');
    let mut csv = String::from("experiment,method,t_noise");
    for c in &COLUMNS {
        let _ = write!(csv, ",d_{0},d_{0}_p", c.key);
    }
    csv.push('\n');

    for (e, base) in clean.iter().enumerate() {
        for (m, method) in methods.iter().enumerate() {
            for (level, runs) in levels.iter().zip(noisy) {
                let with = &runs[e];
                let _ = write!(md, "| {} | {} | {level} |", base.experiment, method.name);
                let _ = write!(
                    csv,
                    "{},{},{level}",
                    base.experiment,
                    csv_field(&method.name)
                );
                for c in &COLUMNS {
                    let a = samples(&with.reps, m, c);
                    let b = samples(&base.reps, m, c);
                    let delta = mean_sd(&a).0 - mean_sd(&b).0;
                    let p = welch_t_test(&a, &b).map_or(f64::NAN, |t| t.p_value);
                    let mark = if p < PAPER_ALPHA { "*" } else { "" };
                    let shown = if delta.is_finite() {
                        format!("{delta:+.*}{mark}", c.decimals)
                    } else {
                        "–".to_string()
                    };
                    let _ = write!(md, " {shown} |");
                    let _ = write!(csv, ",{},{}", csv_number(delta), csv_number(p));
                }
                md.push('\n');
                csv.push('\n');
            }
        }
    }
    (md, csv)
}

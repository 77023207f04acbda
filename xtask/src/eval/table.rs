//! `table.md` / `table.csv`: the paper's Table 3 for our methods. Per experiment, one row
//! per method; each column the mean over the repetitions with its compact-letter group
//! from pairwise two-sided Welch t-tests at p = 0.05 (`a` = the best group; methods that
//! share a letter are not significantly different; for IDSW, map error and count error
//! lower is better). HOTA, LocA, DetA, AssA and MOTA are in %, IDSW is the mean over the
//! repetitions of the IDSW summed over a repetition's sequences (as the paper's table).

use super::columns::{COLUMNS, Column, ExperimentResults, mean_sd, samples};
use super::methods::Method;
use motdetr_metrics::stats::{PAPER_ALPHA, compact_letter_display};
use std::fmt::Write as _;

/// Letters of each method in one column, `None` where no test was possible: a method
/// whose values are not all finite (e.g. no map without positions) is left out of the
/// comparison, and with fewer than two repetitions no variance can be estimated.
pub fn column_letters(
    results: &ExperimentResults,
    column: &Column,
    n: usize,
) -> Vec<Option<String>> {
    let all: Vec<Vec<f64>> = (0..n).map(|m| samples(&results.reps, m, column)).collect();
    let kept: Vec<usize> = (0..n)
        .filter(|&m| all[m].len() >= 2 && all[m].iter().all(|v| v.is_finite()))
        .collect();
    let mut out = vec![None; n];
    if kept.is_empty() {
        return out;
    }
    let kept_samples: Vec<&[f64]> = kept.iter().map(|&m| all[m].as_slice()).collect();
    if let Ok(letters) = compact_letter_display(&kept_samples, column.better, PAPER_ALPHA) {
        for (m, l) in kept.into_iter().zip(letters) {
            out[m] = Some(l);
        }
    }
    out
}

/// Renders the Markdown and CSV texts.
pub fn render(results: &[ExperimentResults], methods: &[Method]) -> (String, String) {
    let n = methods.len();
    let mut md = String::new();
    let reps = results.first().map_or(0, |r| r.reps.len());
    let _ = writeln!(md, "# Tracking performance (the paper's Table 3)\n");
    let _ = writeln!(
        md,
        "Mean over {reps} repetitions. HOTA, LocA, DetA, AssA, MOTA in %; IDSW summed over a \
         repetition's sequences; map error: mean distance (m) of matched map objects to the \
         true centres; count error: mean |map objects - true objects| per sequence. Letters: \
         groups from pairwise Welch t-tests (p = {PAPER_ALPHA}), `a` the best; `–`: not \
         available.\n"
    );
    md.push_str("| Experiment | Method |");
    for c in &COLUMNS {
        let arrow = match c.better {
            motdetr_metrics::stats::Better::Higher => "↑",
            motdetr_metrics::stats::Better::Lower => "↓",
        };
        let _ = write!(md, " {}{arrow} |", c.header);
    }
    md.push_str("\n|---|---|");
    md.push_str(&"---:|".repeat(COLUMNS.len()));
    md.push('\n');

    let mut csv = String::from("experiment,method,reps");
    for c in &COLUMNS {
        let _ = write!(csv, ",{0},{0}_sd,{0}_group", c.key);
    }
    csv.push('\n');

    for r in results {
        let letters: Vec<Vec<Option<String>>> =
            COLUMNS.iter().map(|c| column_letters(r, c, n)).collect();
        for (m, method) in methods.iter().enumerate() {
            let _ = write!(md, "| {} | {} |", r.experiment, method.name);
            let _ = write!(
                csv,
                "{},{},{}",
                r.experiment,
                csv_field(&method.name),
                r.reps.len()
            );
            for (c, column) in COLUMNS.iter().enumerate() {
                let (mean, sd) = mean_sd(&samples(&r.reps, m, column));
                let group = letters[c][m].as_deref().unwrap_or("");
                let shown = column.format(mean);
                if group.is_empty() {
                    let _ = write!(md, " {shown} |");
                } else {
                    let _ = write!(md, " {shown} ({group}) |");
                }
                let _ = write!(csv, ",{},{},{group}", csv_number(mean), csv_number(sd));
            }
            md.push('\n');
            csv.push('\n');
        }
    }
    (md, csv)
}

/// Empty for NaN (CSV readers take that as missing), else Rust's shortest exact form.
pub fn csv_number(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// Quotes a field holding a comma or a quote.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

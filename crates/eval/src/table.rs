//! `table.md` / `table.csv`: the paper's Table 3 for our methods. Per experiment, one row
//! per method; each column the mean over the repetitions with its compact-letter group
//! from pairwise two-sided Welch t-tests at p = 0.05 (`a` = the best group; methods that
//! share a letter are not significantly different; for IDSW, map error and count error
//! lower is better). HOTA, LocA, DetA, AssA and MOTA are in %, IDSW is the mean over the
//! repetitions of the IDSW summed over a repetition's sequences (as the paper's table).

use crate::Method;
use crate::columns::{COLUMNS, Column, ExperimentResults, mean_sd, samples};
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::repetition::{MapScore, MethodResult, RepResult};
    use crate::{TrackerSettings, pose_noise_table};
    use motdetr_data::Experiment;
    use motdetr_track::TrackerKind;
    use std::collections::BTreeMap;

    pub(crate) fn method(name: &str) -> Method {
        Method {
            name: name.into(),
            slug: name.to_lowercase(),
            tracker: TrackerKind::MotDetr,
            detections: 0,
            settings: TrackerSettings::default(),
        }
    }

    /// A repetition where the methods score `hota[m]` and have a map error `map[m]`.
    pub(crate) fn rep(k: usize, t_noise: f64, hota: &[f64], map: &[f64]) -> RepResult {
        RepResult {
            experiment: Experiment::RealSort,
            repetition: k,
            t_noise,
            methods: hota
                .iter()
                .zip(map)
                .map(|(&h, &e)| MethodResult {
                    method: String::new(),
                    slug: String::new(),
                    combined: BTreeMap::from([("HOTA".to_string(), h), ("IDSW".into(), 2.0)]),
                    hota_per_alpha: vec![h; 19],
                    sequences: BTreeMap::new(),
                    map: MapScore {
                        mean_error_m: e,
                        abs_count_error: 1.0,
                        estimated: 0,
                        truth: 0,
                        matched: 0,
                        spurious: 0,
                        missed: 0,
                    },
                    tracks: Vec::new(),
                })
                .collect(),
        }
    }

    #[test]
    fn rows_have_means_and_letters_and_missing_values_have_neither() {
        let methods = [method("A, good"), method("B")];
        let results = [ExperimentResults {
            experiment: Experiment::RealSort,
            reps: vec![
                rep(1, 0.0, &[0.90, 0.50], &[0.010, f64::NAN]),
                rep(2, 0.0, &[0.91, 0.52], &[0.012, f64::NAN]),
                rep(3, 0.0, &[0.92, 0.51], &[0.011, f64::NAN]),
            ],
        }];
        let (md, csv) = render(&results, &methods);
        // HOTA in % with the better group `a`; DetA not measured: `–`, no letter.
        assert!(
            md.contains("| real-sort | A, good | 91.00 (a) | – |"),
            "{md}"
        );
        assert!(md.contains("| real-sort | B | 51.00 (b) |"), "{md}");
        assert!(
            md.contains("| 2.0 (a) | – | 1.00 (a) |\n"),
            "B has no map error: {md}"
        );
        let lines: Vec<&str> = csv.lines().collect();
        assert!(lines[0].starts_with("experiment,method,reps,HOTA,HOTA_sd,HOTA_group,LocA"));
        // The name with a comma is quoted; the sd of 90, 91, 92 is 1.
        assert!(
            lines[1].starts_with("real-sort,\"A, good\",3,91,1,a,,,"),
            "{}",
            lines[1]
        );
        let b: Vec<&str> = lines[2].split(',').collect();
        assert_eq!(&b[..6], ["real-sort", "B", "3", "51", "1", "b"]);
        // Not measured (LocA), or not available (B's map error): empty fields, no group.
        assert_eq!(&b[6..9], ["", "", ""]);
        let map_error = 3 + 3 * 6;
        assert_eq!(&b[map_error..map_error + 3], ["", "", ""]);
        // One repetition: no variance, so no letters.
        let one = [ExperimentResults {
            experiment: Experiment::RealSort,
            reps: vec![rep(1, 0.0, &[0.9, 0.5], &[0.01, 0.02])],
        }];
        assert!(!render(&one, &methods).0.contains("(a)"));
    }

    #[test]
    fn pose_noise_deltas_are_marked_where_significant() {
        let methods = [method("A")];
        // Three repetitions whose second value starts at `base` (the first stays put).
        let results = |t_noise: f64, base: f64| ExperimentResults {
            experiment: Experiment::RealSort,
            reps: (1..=3)
                .map(|k| {
                    let step = 0.001 * k as f64;
                    rep(k, t_noise, &[0.90 + step], &[base + step])
                })
                .collect(),
        };
        let clean = [results(0.0, 0.010)];
        let noisy = [vec![results(0.05, 0.030)]];
        let (md, csv) = pose_noise_table::render(&clean, &[0.05], &noisy, &methods, false);
        assert!(md.contains("| real-sort | A | 0.05 | +0.00 |"), "{md}");
        assert!(md.contains("+0.0200*"), "the map error moved: {md}");
        assert!(md.contains("the network is not re-run"), "{md}");
        assert!(
            csv.lines()
                .nth(1)
                .unwrap()
                .starts_with("real-sort,A,0.05,0,")
        );
    }
}

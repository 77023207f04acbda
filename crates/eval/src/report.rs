//! What an evaluation measured ([`Report`]) and the files it is written as
//! ([`write_report`]):
//! ```text
//! OUT/<experiment>-r<k>/gt/<seq>/gt/gt.txt, seqinfo.ini, seqmaps/, sequences.json   (data crate)
//! OUT/<experiment>-r<k>/trackers/<method-slug>/data/<seq>.txt                       (MOTChallenge)
//! OUT/<experiment>-r<k>/metrics.json      combined + per-sequence metrics, map scores, per method
//! OUT/<experiment>.json                   the experiment's draw (data crate)
//! OUT/table.md, OUT/table.csv             Table 3 with letter groups
//! OUT/hota_alpha.json                     HOTA per alpha per method per experiment
//! OUT/pose-noise-<t>/...                  the same folders per noise level
//! OUT/pose_noise.md, OUT/pose_noise.csv   Table 6: deltas against no noise, `*` significant
//! OUT/eval.json                           the options and the rows
//! ```
//! The `gt/` and `trackers/` folders are TrackEval's layout, so TrackEval (or `cargo xtask
//! metrics`) scores them to the same numbers.

use crate::columns::{COLUMNS, ExperimentResults, mean_sd, samples};
use crate::evaluate::DrawnExperiment;
use crate::io::{write_json, write_text};
use crate::{EvalError, Method, Options, ViewDetections, hota_alpha, pose_noise_table, table};
use motdetr_data::sequences::write_sequences;
use motdetr_data::{Dataset, Experiment};
use motdetr_track::to_mot_text;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Everything [`crate::evaluate`] measured.
#[derive(Debug, Clone)]
pub struct Report {
    /// The options it ran with, without the detection sets (`eval.json`'s `options`).
    pub options: Options,
    /// The dataset the sequences were drawn from (its ground truth is written with them).
    pub dataset: Dataset,
    /// The table rows, in order.
    pub methods: Vec<Method>,
    /// The clean detection sets as the trackers got them (score floor, depth boxes,
    /// recomputed positions applied), in `options.detections` order.
    pub detections: Vec<ViewDetections>,
    /// Per experiment run, the drawn sequences (the same at every noise level).
    pub drawn: Vec<DrawnExperiment>,
    /// Per experiment run (in `drawn` order), every repetition's results; each method's
    /// result holds its tracker rows per sequence.
    pub clean: Vec<ExperimentResults>,
    /// `(T_noise, results per experiment)` per pose-noise level.
    pub noisy: Vec<(f64, Vec<ExperimentResults>)>,
    /// Every noisy level was detected by the network from noisy inputs (rather than made by
    /// moving the clean detections' positions).
    pub network_rerun: bool,
    /// Experiments left out because the dataset has no test views for them.
    pub skipped: Vec<Experiment>,
}

impl Report {
    /// Mean over the repetitions of the combined HOTA (%) of every method, per experiment:
    /// `(experiment, method name, HOTA)`.
    pub fn mean_hota(&self) -> Vec<(Experiment, &str, f64)> {
        let hota = &COLUMNS[0];
        self.clean
            .iter()
            .flat_map(|r| {
                self.methods.iter().enumerate().map(move |(m, method)| {
                    let (mean, _) = mean_sd(&samples(&r.reps, m, hota));
                    (r.experiment, method.name.as_str(), mean)
                })
            })
            .collect()
    }
}

/// The run's options and rows (`eval.json`).
#[derive(Serialize)]
struct EvalSummary<'a> {
    options: &'a Options,
    methods: Vec<MethodSummary<'a>>,
    experiments: Vec<String>,
}

#[derive(Serialize)]
struct MethodSummary<'a> {
    name: &'a str,
    slug: &'a str,
    tracker: &'static str,
    detections: usize,
}

/// Writes `report` under `out` (see the module docs; folders created, every file written
/// atomically, files of the same names replaced). Returns the table files written
/// (table.md, table.csv, hota_alpha.json, pose_noise.*, eval.json), not the per-repetition
/// folders.
pub fn write_report(report: &Report, out: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let clean = std::iter::once((None, &report.clean));
    let noisy = report.noisy.iter().map(|(t, r)| (Some(*t), r));
    for (t_noise, results) in clean.chain(noisy) {
        let root = match t_noise {
            None => out.to_path_buf(),
            Some(t) => out.join(format!("pose-noise-{t}")),
        };
        for (drawn, result) in report.drawn.iter().zip(results) {
            write_benches(&report.dataset, drawn, result, &root)?;
        }
    }

    let mut files = Vec::new();
    let (md, csv) = table::render(&report.clean, &report.methods);
    for (name, text) in [("table.md", md), ("table.csv", csv)] {
        write_text(&out.join(name), &text)?;
        files.push(out.join(name));
    }
    let alpha_path = out.join("hota_alpha.json");
    write_json(
        &alpha_path,
        &hota_alpha::to_json(&report.clean, &report.methods),
    )?;
    files.push(alpha_path);
    if !report.noisy.is_empty() {
        let levels: Vec<f64> = report.noisy.iter().map(|(t, _)| *t).collect();
        let runs: Vec<Vec<ExperimentResults>> =
            report.noisy.iter().map(|(_, r)| r.clone()).collect();
        let (md, csv) = pose_noise_table::render(
            &report.clean,
            &levels,
            &runs,
            &report.methods,
            report.network_rerun,
        );
        for (name, text) in [("pose_noise.md", md), ("pose_noise.csv", csv)] {
            write_text(&out.join(name), &text)?;
            files.push(out.join(name));
        }
    }
    let summary = EvalSummary {
        options: &report.options,
        methods: report
            .methods
            .iter()
            .map(|m| MethodSummary {
                name: &m.name,
                slug: &m.slug,
                tracker: m.tracker.name(),
                detections: m.detections,
            })
            .collect(),
        experiments: report
            .clean
            .iter()
            .map(|r| r.experiment.to_string())
            .collect(),
    };
    let summary_path = out.join("eval.json");
    write_json(&summary_path, &summary)?;
    files.push(summary_path);
    Ok(files)
}

/// One experiment's benchmark folders under `root`: the ground truth (data crate), every
/// method's tracker files and each repetition's `metrics.json`.
fn write_benches(
    dataset: &Dataset,
    drawn: &DrawnExperiment,
    result: &ExperimentResults,
    root: &Path,
) -> Result<(), EvalError> {
    write_sequences(dataset, &drawn.repetitions, &drawn.options, root).map_err(|e| {
        EvalError::data(format!("writing ground truth under {}", root.display()), e)
    })?;
    for (rep, rep_result) in drawn.repetitions.iter().zip(&result.reps) {
        let bench = root.join(rep.bench_name(result.experiment));
        for method in &rep_result.methods {
            for tracks in &method.tracks {
                let path = bench
                    .join("trackers")
                    .join(&method.slug)
                    .join("data")
                    .join(format!("{}.txt", tracks.sequence));
                write_text(&path, &to_mot_text(&tracks.rows))?;
            }
        }
        write_json(&bench.join("metrics.json"), rep_result)?;
    }
    Ok(())
}

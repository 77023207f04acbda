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
//!
//! Written into an earlier output (a folder holding `eval.json`), the entries of this layout
//! that the new report does not produce are removed ([`stale_outputs`]): another run's
//! noise levels, repetitions, experiments, row folders and sequences would otherwise stand
//! beside the new `eval.json` as if they were its results (TrackEval scores every tracker
//! folder it finds). Anything else in the folder is left alone.

use crate::columns::{COLUMNS, ExperimentResults, mean_sd, samples};
use crate::evaluate::DrawnExperiment;
use crate::io::{write_json, write_text};
use crate::{EvalError, Method, Options, ViewDetections, hota_alpha, pose_noise_table, table};
use motdetr_data::sequences::write_sequences;
use motdetr_data::{Dataset, Experiment};
use motdetr_track::to_mot_text;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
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
/// atomically, files of the same names replaced, an earlier output's [`stale_outputs`]
/// removed before `eval.json`, written last). Returns the table files written (table.md,
/// table.csv, hota_alpha.json, pose_noise.*, eval.json), not the per-repetition folders.
pub fn write_report(report: &Report, out: &Path) -> Result<Vec<PathBuf>, EvalError> {
    // Listed before anything is written: `eval.json` says whether `out` is an earlier output.
    let stale = stale_outputs(report, out)?;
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
    for path in &stale {
        // A stale `gt/<sequence>/` is already gone: `write_sequences` swaps in each bench
        // folder's `gt/` whole.
        let meta = match std::fs::symlink_metadata(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            meta => meta.map_err(|e| EvalError::io(path, e))?,
        };
        let removed = if meta.is_dir() {
            std::fs::remove_dir_all(path)
        } else {
            std::fs::remove_file(path)
        };
        removed.map_err(|e| EvalError::io(path, e))?;
    }
    let summary_path = out.join("eval.json");
    write_json(&summary_path, &summary)?;
    files.push(summary_path);
    Ok(files)
}

/// What [`write_report`] removes from `out` before writing `report`'s `eval.json`: the
/// entries of the layout (module docs) that an earlier report wrote and this one does not,
/// sorted. Only in an earlier output (`out/eval.json` exists), and only entries that are
/// provably the layout's: `pose_noise.md` / `.csv` without noise levels; `pose-noise-<t>/`
/// of another level holding an `<experiment>.json`; per root (`out` and each level's
/// folder), `<experiment>.json` of an experiment not run; `<experiment>-r<k>/` not drawn
/// that holds a `sequences.json`; in a drawn one, `trackers/<slug>/` of a row the earlier
/// `eval.json` lists and this report has not (a tracker folder a user added for TrackEval
/// is not the program's, and stays), and `gt/<sequence>/` and
/// `trackers/<slug>/data/<sequence>.txt` of a sequence not drawn.
pub fn stale_outputs(report: &Report, out: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let mut stale = Vec::new();
    let earlier = out.join("eval.json");
    if !earlier.is_file() {
        return Ok(stale);
    }
    let earlier_slugs = earlier_row_slugs(&earlier);
    if report.noisy.is_empty() {
        for name in ["pose_noise.md", "pose_noise.csv"] {
            if out.join(name).is_file() {
                stale.push(out.join(name));
            }
        }
    }
    let levels: BTreeSet<String> = report
        .noisy
        .iter()
        .map(|(t, _)| format!("pose-noise-{t}"))
        .collect();
    let mut roots = vec![out.to_path_buf()];
    for (name, path) in dirs(out)? {
        let is_level = name
            .strip_prefix("pose-noise-")
            .is_some_and(|t| t.parse::<f64>().is_ok());
        if !is_level {
            continue;
        }
        if levels.contains(&name) {
            roots.push(path);
        } else if Experiment::ALL
            .iter()
            .any(|e| path.join(format!("{}.json", e.as_str())).is_file())
        {
            stale.push(path);
        }
    }
    // Per bench folder this report writes: its sequences and its rows' folder names.
    let mut benches: BTreeMap<String, (BTreeSet<String>, BTreeSet<String>)> = BTreeMap::new();
    for (drawn, result) in report.drawn.iter().zip(&report.clean) {
        for (rep, rep_result) in drawn.repetitions.iter().zip(&result.reps) {
            let sequences = rep.sequences.iter().map(|q| q.name.clone()).collect();
            let slugs = rep_result.methods.iter().map(|m| m.slug.clone()).collect();
            benches.insert(rep.bench_name(result.experiment), (sequences, slugs));
        }
    }
    let experiments: BTreeSet<&str> = report.clean.iter().map(|r| r.experiment.as_str()).collect();
    for root in &roots {
        for e in Experiment::ALL {
            let index = root.join(format!("{}.json", e.as_str()));
            if !experiments.contains(e.as_str()) && index.is_file() {
                stale.push(index);
            }
        }
        for (name, bench) in dirs(root)? {
            let is_bench = Experiment::ALL.iter().any(|e| {
                name.strip_prefix(e.as_str())
                    .and_then(|rest| rest.strip_prefix("-r"))
                    .is_some_and(|k| k.parse::<usize>().is_ok())
            });
            if !is_bench {
                continue;
            }
            let Some((sequences, slugs)) = benches.get(&name) else {
                if bench.join("sequences.json").is_file() {
                    stale.push(bench);
                }
                continue;
            };
            for (sequence, path) in dirs(&bench.join("gt"))? {
                if !sequences.contains(&sequence) {
                    stale.push(path);
                }
            }
            for (slug, tracker) in dirs(&bench.join("trackers"))? {
                if !slugs.contains(&slug) {
                    if earlier_slugs.contains(&slug) {
                        stale.push(tracker);
                    }
                    continue;
                }
                let data = tracker.join("data");
                for file in entries(&data)? {
                    let name = file.file_name().map(|n| n.to_string_lossy().into_owned());
                    let drawn = name
                        .as_deref()
                        .and_then(|n| n.strip_suffix(".txt"))
                        .is_none_or(|q| sequences.contains(q));
                    if !drawn && file.is_file() {
                        stale.push(file);
                    }
                }
            }
        }
    }
    stale.sort();
    Ok(stale)
}

/// The row folder names (`methods[].slug`) an earlier `eval.json` lists; none when it
/// cannot be read (then no row folder counts as the program's).
fn earlier_row_slugs(eval_json: &Path) -> BTreeSet<String> {
    #[derive(serde::Deserialize)]
    struct Row {
        slug: String,
    }
    #[derive(serde::Deserialize)]
    struct Earlier {
        methods: Vec<Row>,
    }
    std::fs::read(eval_json)
        .ok()
        .and_then(|bytes| serde_json::from_slice::<Earlier>(&bytes).ok())
        .map(|e| e.methods.into_iter().map(|r| r.slug).collect())
        .unwrap_or_default()
}

/// The entries of `dir`, sorted; none when it does not exist.
fn entries(dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let read = match std::fs::read_dir(dir) {
        Ok(r) => r,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(EvalError::io(dir, e)),
    };
    let mut paths = read
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| EvalError::io(dir, e))?;
    paths.sort();
    Ok(paths)
}

/// The folders in `dir` (not links to folders) as (name, path), sorted.
fn dirs(dir: &Path) -> Result<Vec<(String, PathBuf)>, EvalError> {
    Ok(entries(dir)?
        .into_iter()
        .filter(|p| std::fs::symlink_metadata(p).is_ok_and(|m| m.is_dir()))
        .filter_map(|p| {
            let name = p.file_name()?.to_str()?.to_string();
            Some((name, p))
        })
        .collect())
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

//! The batch evaluation: the paper's tracking experiments (Table 3) and pose-noise study
//! (Table 6) from per-view detection sets, computed in memory.
//!
//! For each experiment and repetition the sequences are drawn by `motdetr_data::sequences`
//! (same seed, same sequences as `cargo xtask sequences`), every frame's detections are
//! looked up by view name in each set ([`crate::frames`]), and every method
//! ([`crate::methods`]) tracks every sequence, once clean and once per pose-noise level.
//! Everything is deterministic given the seed; [`crate::write_report`] writes it.

use crate::columns::ExperimentResults;
use crate::repetition::{RepContext, run_repetition};
use crate::{
    EvalError, EvalObserver, ExperimentChoice, Options, Report, ViewDetections, methods,
    prepare_detections,
};
use motdetr_data::sequences::{SequenceOptions, build_sequences, pools};
use motdetr_data::{CaptureKind, Dataset, Experiment, Repetition};
use std::sync::Mutex;

/// One experiment's drawn repetitions: the same sequences serve every noise level.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawnExperiment {
    pub options: SequenceOptions,
    pub repetitions: Vec<Repetition>,
}

/// Runs every selected experiment, repetition and noise level (see the module docs) on
/// `options.detections` (one table row per set, plus the baselines on the first 3D set).
/// Writes nothing; progress goes to `observer`. Errors name the option, the detections set
/// and view, or the experiment, repetition, method, sequence and frame at fault.
pub fn evaluate(options: &Options, observer: &mut dyn EvalObserver) -> Result<Report, EvalError> {
    options.check()?;
    let dataset = Dataset::open(&options.data)
        .map_err(|e| EvalError::data(format!("opening dataset {}", options.data.display()), e))?;
    let detection_sets = prepare_detections(options, &dataset, &options.detections)?;
    // Detected from noisy poses already: only the score floor applies.
    let noisy_sets: Vec<(f64, Vec<ViewDetections>)> = options
        .noisy_detections
        .iter()
        .map(|(t, sets)| {
            let kept = sets
                .iter()
                .map(|s| match options.min_score > 0.0 {
                    true => s.with_min_score(options.min_score),
                    false => s.clone(),
                })
                .collect();
            (*t, kept)
        })
        .collect();
    let methods = methods::methods(&detection_sets, options.tracker)?;
    let (experiments, skipped) = selected_experiments(&dataset, options.experiment)?;
    for &e in &skipped {
        observer.warning(&format!(
            "{} has no test views for {e} (split test, capture {}); skipped",
            dataset.dir().display(),
            match e.capture() {
                CaptureKind::RobotPath => "robot_path",
                CaptureKind::Random5Dof => "random_5dof",
            }
        ));
    }

    // Draw every experiment's sequences first, so a view missing from a set fails fast.
    let mut drawn = Vec::new();
    for &experiment in &experiments {
        let seq_options = SequenceOptions {
            experiment,
            reps: options.reps,
            len: options.len,
            seed: options.seed,
        };
        let reps = build_sequences(&dataset, &seq_options)
            .map_err(|e| EvalError::data(String::new(), e))?;
        check_views(&dataset, &reps, &detection_sets)?;
        for (_, level) in &noisy_sets {
            check_views(&dataset, &reps, level)?;
        }
        drawn.push(DrawnExperiment {
            options: seq_options,
            repetitions: reps,
        });
    }

    let conditions: Vec<Option<f64>> = std::iter::once(None)
        .chain(options.pose_noise.iter().copied().map(Some))
        .collect();
    let sequences_per_condition: usize = drawn
        .iter()
        .flat_map(|d| d.repetitions.iter().map(|r| r.sequences.len()))
        .sum();
    observer.started(sequences_per_condition * conditions.len());

    let noisy_level = |t: f64| {
        noisy_sets
            .iter()
            .find(|(level, sets)| *level == t && sets.len() == detection_sets.len())
            .map(|(_, sets)| sets.as_slice())
    };
    let mut clean = Vec::new();
    let mut noisy = Vec::new();
    for t_noise in conditions {
        let detected_noisy = t_noise.and_then(noisy_level);
        let ctx = RepContext {
            dataset: &dataset,
            sets: detected_noisy.unwrap_or(&detection_sets),
            methods: &methods,
            seed: options.seed,
            match_radius: options.match_radius,
            t_noise,
            noise_in_detections: detected_noisy.is_some(),
            centre_shift: options.centre_shift,
            map_min_hits: options.map_min_hits,
        };
        let mut results = Vec::new();
        for d in &drawn {
            let experiment = d.options.experiment;
            let mut rep_results = Vec::with_capacity(d.repetitions.len());
            for rep in &d.repetitions {
                observer.repetition(experiment, rep.index, t_noise);
                let shared = Mutex::new(&mut *observer);
                let done = |sequence: &str| {
                    if let Ok(mut o) = shared.lock() {
                        o.sequence_done(sequence);
                    }
                };
                rep_results.push(run_repetition(&ctx, experiment, rep, &done)?);
            }
            results.push(ExperimentResults {
                experiment,
                reps: rep_results,
            });
        }
        match t_noise {
            None => clean = results,
            Some(t) => noisy.push((t, results)),
        }
    }
    observer.finished();

    let network_rerun = !options.pose_noise.is_empty()
        && options.pose_noise.iter().all(|&t| noisy_level(t).is_some());
    Ok(Report {
        options: options.settings(),
        dataset,
        methods,
        detections: detection_sets,
        drawn,
        clean,
        noisy,
        network_rerun,
        skipped,
    })
}

/// The experiments to run and those skipped: a named one must have test views (the data
/// crate's error says which); `All` keeps those that do and skips the rest.
fn selected_experiments(
    dataset: &Dataset,
    choice: ExperimentChoice,
) -> Result<(Vec<Experiment>, Vec<Experiment>), EvalError> {
    let one = match choice {
        ExperimentChoice::RealSort => Some(Experiment::RealSort),
        ExperimentChoice::RealRandom => Some(Experiment::RealRandom),
        ExperimentChoice::SyntheticRandom => Some(Experiment::SyntheticRandom),
        ExperimentChoice::All => None,
    };
    if let Some(e) = one {
        return Ok((vec![e], Vec::new()));
    }
    let (run, skipped): (Vec<Experiment>, Vec<Experiment>) = Experiment::ALL
        .into_iter()
        .partition(|&e| !pools(dataset, e).is_empty());
    if run.is_empty() {
        return Err(EvalError::Dataset {
            dir: dataset.dir().to_path_buf(),
            message: "no test views for any experiment (needs images with split `test`)".into(),
        });
    }
    Ok((run, skipped))
}

/// Every view a drawn sequence uses must be in every detections set.
fn check_views(
    dataset: &Dataset,
    reps: &[Repetition],
    sets: &[ViewDetections],
) -> Result<(), EvalError> {
    let mut needed: Vec<usize> = reps
        .iter()
        .flat_map(|r| r.sequences.iter().flat_map(|s| s.views.iter().copied()))
        .collect();
    needed.sort_unstable();
    needed.dedup();
    for set in sets {
        let missing: Vec<String> = needed
            .iter()
            .map(|&i| dataset.name(i))
            .filter(|n| !set.views.contains_key(n))
            .collect();
        if !missing.is_empty() {
            let shown: Vec<&str> = missing.iter().take(5).map(String::as_str).collect();
            return Err(set.error(format!(
                "lacks {} of the {} views the sequences need (e.g. {}); every view must be \
                 present, with [] when nothing was detected",
                missing.len(),
                needed.len(),
                shown.join(", ")
            )));
        }
    }
    Ok(())
}

//! One repetition of one experiment (at one pose-noise level): every method on every
//! sequence, its MOTChallenge rows (what [`crate::write_report`] writes in TrackEval's
//! layout), metrics combined over the sequences as TrackEval's COMBINED_SEQ, and the 3D map
//! scored against the true tomato centres.

use crate::frames::{NoiseSpec, SequenceFrames, sequence_frames};
use crate::oracle::is_scored_tomato;
use crate::{EvalError, Method, ViewDetections};
use motdetr_data::sequences::{Repetition, SequenceSpec, sequence_gt_rows};
use motdetr_data::{Dataset, Experiment};
use motdetr_metrics::mot::{MotResult, combine, evaluate_sequence};
use motdetr_metrics::motchallenge::MotRow as MetricsRow;
use motdetr_track::nalgebra::Vector3;
use motdetr_track::{MapEvaluation, MotRow, evaluate_map};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// What every repetition shares.
pub struct RepContext<'a> {
    pub dataset: &'a Dataset,
    pub sets: &'a [ViewDetections],
    pub methods: &'a [Method],
    pub seed: u64,
    /// Largest distance (m) at which a map object matches a true centre.
    pub match_radius: f64,
    /// `T_noise`, `None` for the clean run.
    pub t_noise: Option<f64>,
    /// `sets` were detected from noisy poses already: do not move their positions again.
    pub noise_in_detections: bool,
    /// Box radii by which positions move towards the fruit's centre.
    pub centre_shift: f64,
    /// Detections a map object needs to count in the map columns.
    pub map_min_hits: u32,
}

/// The map of one method over a repetition's sequences.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapScore {
    /// Mean distance (m) of matched map objects to their true centres, pooled over the
    /// sequences; NaN (JSON null) when nothing matched or the detections had no positions.
    pub mean_error_m: f64,
    /// Mean over sequences of |located map objects - true objects|; NaN without positions.
    pub abs_count_error: f64,
    pub estimated: usize,
    pub truth: usize,
    pub matched: usize,
    pub spurious: usize,
    pub missed: usize,
}

/// One method in one repetition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodResult {
    pub method: String,
    pub slug: String,
    /// TrackEval's names, combined over the sequences (fractions, counts as numbers).
    pub combined: BTreeMap<String, f64>,
    /// Combined HOTA at each of the 19 alphas (0.05 ... 0.95).
    pub hota_per_alpha: Vec<f64>,
    pub sequences: BTreeMap<String, BTreeMap<String, f64>>,
    pub map: MapScore,
    /// The tracker's MOTChallenge rows on each sequence, in the repetition's sequence order
    /// (`trackers/<slug>/data/<sequence>.txt`; not in `metrics.json`).
    #[serde(skip)]
    pub tracks: Vec<SequenceTracks>,
}

/// One method's output on one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceTracks {
    pub sequence: String,
    /// Frame order; frames count from 1, boxes in pixels.
    pub rows: Vec<MotRow>,
}

/// Everything measured in one repetition: `metrics.json` of the bench folder.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RepResult {
    pub experiment: Experiment,
    pub repetition: usize,
    /// 0 for the clean run.
    pub t_noise: f64,
    pub methods: Vec<MethodResult>,
}

/// One method on one sequence.
struct SequenceScore {
    mot: MotResult,
    map: Option<MapEvaluation>,
    rows: Vec<MotRow>,
}

/// Runs `rep` (sequences in parallel); `sequence_done` is called with each sequence's name
/// as it finishes, from the worker threads.
pub fn run_repetition(
    ctx: &RepContext,
    experiment: Experiment,
    rep: &Repetition,
    sequence_done: &(dyn Fn(&str) + Sync),
) -> Result<RepResult, EvalError> {
    let at = format!("{} repetition {}", experiment, rep.index);
    // `collect` keeps the sequences' order, so results are deterministic.
    let per_sequence: Vec<Vec<SequenceScore>> = rep
        .sequences
        .par_iter()
        .map(|seq| {
            let r = run_sequence(ctx, &at, rep.index, seq);
            sequence_done(&seq.name);
            r
        })
        .collect::<Result<_, _>>()?;

    let mut methods = Vec::with_capacity(ctx.methods.len());
    for (m, method) in ctx.methods.iter().enumerate() {
        let mots: Vec<MotResult> = per_sequence.iter().map(|s| s[m].mot.clone()).collect();
        let combined = combine(&mots);
        let maps: Vec<&MapEvaluation> = per_sequence
            .iter()
            .filter_map(|s| s[m].map.as_ref())
            .collect();
        methods.push(MethodResult {
            method: method.name.clone(),
            slug: method.slug.clone(),
            combined: combined.metrics(),
            hota_per_alpha: combined.per_alpha()["HOTA"].clone(),
            sequences: rep
                .sequences
                .iter()
                .zip(&mots)
                .map(|(s, r)| (s.name.clone(), r.metrics()))
                .collect(),
            map: map_score(&maps),
            tracks: rep
                .sequences
                .iter()
                .zip(&per_sequence)
                .map(|(s, scores)| SequenceTracks {
                    sequence: s.name.clone(),
                    rows: scores[m].rows.clone(),
                })
                .collect(),
        });
    }
    Ok(RepResult {
        experiment,
        repetition: rep.index,
        t_noise: ctx.t_noise.unwrap_or(0.0),
        methods,
    })
}

/// The ground truth of `seq` as the metrics crate's rows.
pub(crate) fn gt_metrics_rows(
    dataset: &Dataset,
    seq: &SequenceSpec,
) -> Result<Vec<MetricsRow>, motdetr_data::DataError> {
    Ok(sequence_gt_rows(dataset, seq)?
        .into_iter()
        .map(|r| {
            let [x, y, w, h] = r.bbox;
            MetricsRow::new(r.frame, r.id, x, y, w, h)
        })
        .collect())
}

/// A tracker's rows as the metrics crate's.
pub(crate) fn tracker_metrics_rows(rows: &[MotRow]) -> Vec<MetricsRow> {
    rows.iter()
        .map(|r| MetricsRow {
            frame: r.frame,
            id: r.id as i64,
            bbox: r.bbox,
            conf: r.conf,
        })
        .collect()
}

/// `at`: the experiment and repetition, for errors.
fn run_sequence(
    ctx: &RepContext,
    at: &str,
    rep: usize,
    seq: &SequenceSpec,
) -> Result<Vec<SequenceScore>, EvalError> {
    let noise = ctx
        .t_noise
        .filter(|_| !ctx.noise_in_detections)
        .map(|t_noise| NoiseSpec {
            t_noise,
            seed: ctx.seed,
            rep,
        });
    let frames = sequence_frames(ctx.dataset, seq, ctx.sets, noise, ctx.centre_shift)?;
    let gt = gt_metrics_rows(ctx.dataset, seq)
        .map_err(|e| EvalError::data(format!("{at}: ground truth of `{}`", seq.name), e))?;
    let truth = true_centres(ctx.dataset, seq);
    let mut scores = Vec::with_capacity(ctx.methods.len());
    for method in ctx.methods {
        let at = format!("{at}: {} on sequence `{}`", method.name, seq.name);
        let (rows, located) = track(method, &frames, ctx.map_min_hits, &at)?;
        let tracker_rows = tracker_metrics_rows(&rows);
        let mot =
            evaluate_sequence(&gt, &tracker_rows, Some(seq.views.len())).map_err(|source| {
                EvalError::Metrics {
                    at: format!("scoring {at}"),
                    source,
                }
            })?;
        let has_positions = frames[method.detections]
            .iter()
            .flatten()
            .any(|d| d.position.is_some());
        let map = match (&truth, has_positions) {
            (Some(truth), true) => Some(evaluate_map(&located, truth, ctx.match_radius).map_err(
                |source| EvalError::Map {
                    at: format!("the map of {at}"),
                    source,
                },
            )?),
            _ => None,
        };
        scores.push(SequenceScore { mot, map, rows });
    }
    Ok(scores)
}

/// Steps a fresh tracker through every frame (empty ones included: each is a predict
/// step); returns its MOTChallenge rows and the located objects of its final map that have
/// at least `map_min_hits` detections. `at` names the run in errors.
fn track(
    method: &Method,
    frames: &SequenceFrames,
    map_min_hits: u32,
    at: &str,
) -> Result<(Vec<MotRow>, Vec<Vector3<f64>>), EvalError> {
    let mut tracker = method.build_tracker()?;
    let mut rows = Vec::new();
    for (f, detections) in frames[method.detections].iter().enumerate() {
        let frame = f as u32 + 1;
        let result = tracker
            .step(frame, detections)
            .map_err(|source| EvalError::Track {
                at: at.to_string(),
                source,
            })?;
        rows.extend(result.mot_rows(detections));
    }
    Ok((rows, tracker.map().located(map_min_hits)))
}

/// The true centres of the tomatoes annotated in the sequence's views (one per track id),
/// or `None` when the annotations carry no `center_3d` (real data without 3D truth).
fn true_centres(dataset: &Dataset, seq: &SequenceSpec) -> Option<Vec<Vector3<f64>>> {
    let mut centres: BTreeMap<i64, [f64; 3]> = BTreeMap::new();
    for &v in &seq.views {
        for a in dataset.annotations(v) {
            if !is_scored_tomato(a) {
                continue;
            }
            if let Some(c) = a.center_3d {
                centres.entry(a.track_id).or_insert(c);
            }
        }
    }
    (!centres.is_empty()).then(|| centres.into_values().map(Vector3::from).collect())
}

/// Pools the sequences' map evaluations (NaN fields when there are none).
fn map_score(maps: &[&MapEvaluation]) -> MapScore {
    let sum = |f: fn(&MapEvaluation) -> usize| maps.iter().map(|m| f(m)).sum::<usize>();
    let matched = sum(|m| m.matched);
    let error_sum: f64 = maps
        .iter()
        .filter(|m| m.matched > 0)
        .map(|m| m.mean_error * m.matched as f64)
        .sum();
    MapScore {
        mean_error_m: if matched > 0 {
            error_sum / matched as f64
        } else {
            f64::NAN
        },
        abs_count_error: if maps.is_empty() {
            f64::NAN
        } else {
            maps.iter().map(|m| m.count_error.abs() as f64).sum::<f64>() / maps.len() as f64
        },
        estimated: sum(|m| m.estimated),
        truth: sum(|m| m.truth),
        matched,
        spurious: sum(|m| m.spurious),
        missed: sum(|m| m.missed),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(matched: usize, mean_error: f64, count_error: i64) -> MapEvaluation {
        MapEvaluation {
            estimated: matched + 1,
            truth: matched + 2,
            matched,
            spurious: 1,
            missed: 2,
            count_error,
            mean_error,
            rmse: mean_error,
            median_error: mean_error,
            max_error: mean_error,
        }
    }

    #[test]
    fn map_scores_pool_the_matches_and_average_the_count_errors() {
        let a = map(2, 0.01, -1);
        let b = map(6, 0.03, 3);
        let s = map_score(&[&a, &b]);
        // (2 x 0.01 + 6 x 0.03) / 8, and (|-1| + |3|) / 2 sequences.
        assert!((s.mean_error_m - 0.025).abs() < 1e-12, "{s:?}");
        assert_eq!(s.abs_count_error, 2.0);
        assert_eq!((s.estimated, s.truth, s.matched), (10, 12, 8));
        assert_eq!((s.spurious, s.missed), (2, 4));
        // A sequence without matches adds no error; no sequences at all: NaN (JSON null).
        let none = map(0, f64::NAN, 2);
        assert!((map_score(&[&a, &none]).mean_error_m - 0.01).abs() < 1e-12);
        let empty = map_score(&[]);
        assert!(empty.mean_error_m.is_nan() && empty.abs_count_error.is_nan());
    }
}

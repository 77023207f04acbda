//! CLEAR MOT (Bernardin & Stiefelhagen 2008), exactly as TrackEval's `metrics/clear.py`.
//!
//! Per frame, a Hungarian matching on `1000 * [tracker id continues the GT's
//! match of the previous processed frame] + IoU`, with pairs below IoU 0.5 scored
//! 0: first keep as many tracks going as possible, then maximise the IoU sum. An
//! identity switch is a matched GT whose last matched tracker id (however long
//! ago) differs. Frames without GT or without tracker boxes are skipped and leave
//! the previous-frame state alone.
//!
//! `MOTP` here is TrackEval's: the mean IoU of the matches (higher is better).
//!
//! [`id_switches`] lists the switches one by one (frame, GT id, the tracker id before and
//! after), from the same matching, so that there are exactly `IDSW` of them: what a viewer
//! marks on a timeline.

use crate::error::MetricsError;
use crate::matching::{Edge, Matcher};
use crate::motchallenge::MotRow;
use crate::sequence::SequenceData;

/// IoU threshold for a CLEAR match.
pub const THRESHOLD: f64 = 0.5;

const EPS: f64 = f64::EPSILON;

/// CLEAR MOT of one sequence or of combined sequences. Field names follow
/// TrackEval (`CLR_TP` is `tp`, ...).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ClearResult {
    pub tp: u64,
    pub fn_: u64,
    pub fp: u64,
    pub idsw: u64,
    /// Mostly tracked: matched in more than 80 % of the frames where the GT is present.
    pub mt: u64,
    /// Partially tracked: at least 20 % and not MT.
    pub pt: u64,
    /// Mostly lost: the rest.
    pub ml: u64,
    pub frag: u64,
    /// `CLR_Frames`: the sequence length (0 on TrackEval's early returns).
    pub frames: u64,
    /// Sum of the IoUs of all matches.
    pub motp_sum: f64,
    pub mota: f64,
    pub motp: f64,
    pub moda: f64,
    pub clr_re: f64,
    pub clr_pr: f64,
    pub mtr: f64,
    pub ptr: f64,
    pub mlr: f64,
    pub smota: f64,
    pub clr_f1: f64,
    pub fp_per_frame: f64,
    pub motal: f64,
}

impl ClearResult {
    /// TrackEval's `_compute_final_fields`: every ratio from the counts.
    fn with_final_fields(mut self) -> Self {
        let (tp, fn_, fp, idsw) = (
            self.tp as f64,
            self.fn_ as f64,
            self.fp as f64,
            self.idsw as f64,
        );
        let num_gt_ids = (self.mt + self.ml + self.pt) as f64;
        self.mtr = self.mt as f64 / num_gt_ids.max(1.0);
        self.mlr = self.ml as f64 / num_gt_ids.max(1.0);
        self.ptr = self.pt as f64 / num_gt_ids.max(1.0);
        self.clr_re = tp / (tp + fn_).max(1.0);
        self.clr_pr = tp / (tp + fp).max(1.0);
        self.moda = (tp - fp) / (tp + fn_).max(1.0);
        self.mota = (tp - fp - idsw) / (tp + fn_).max(1.0);
        self.motp = self.motp_sum / tp.max(1.0);
        self.smota = (self.motp_sum - fp - idsw) / (tp + fn_).max(1.0);
        self.clr_f1 = tp / (tp + 0.5 * fn_ + 0.5 * fp).max(1.0);
        self.fp_per_frame = fp / (self.frames as f64).max(1.0);
        let safe_log_idsw = if self.idsw > 0 { idsw.log10() } else { idsw };
        self.motal = (tp - fp - safe_log_idsw) / (tp + fn_).max(1.0);
        self
    }
}

/// One identity switch: in `frame` the ground-truth object `gt_id` was matched to tracker
/// id `to`, and its last match before (however many frames ago) was tracker id `from`.
/// Ids are the rows' own, not the relabelled ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IdSwitch {
    /// 1-based, as in the MOTChallenge rows.
    pub frame: u32,
    pub gt_id: i64,
    pub from: i64,
    pub to: i64,
}

/// A switch in [`SequenceData`]'s labels: 0-based frame, relabelled ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelledSwitch {
    pub frame: usize,
    pub gt: u32,
    pub from: u32,
    pub to: u32,
}

/// CLEAR MOT of one sequence (TrackEval `CLEAR.eval_sequence`).
pub fn eval_sequence(data: &SequenceData) -> Result<ClearResult, MetricsError> {
    eval_sequence_impl(data, None)
}

/// [`eval_sequence`] and its identity switches in frame order (`result.idsw` of them), in
/// the sequence's labels.
pub fn eval_sequence_switches(
    data: &SequenceData,
) -> Result<(ClearResult, Vec<LabelledSwitch>), MetricsError> {
    let mut switches = Vec::new();
    let r = eval_sequence_impl(data, Some(&mut switches))?;
    Ok((r, switches))
}

/// The identity switches of one sequence given as MOTChallenge rows (the arguments of
/// [`crate::mot::evaluate_sequence`]), in frame order, with the rows' own ids: exactly the
/// switches CLEAR's `IDSW` counts.
///
/// ```
/// use motdetr_metrics::{MotRow, clear::{IdSwitch, id_switches}};
///
/// let gt: Vec<MotRow> = (1..=4).map(|t| MotRow::new(t, 1, 0.0, 0.0, 10.0, 10.0)).collect();
/// // The tracker calls the object 5, then 8 from frame 3 on.
/// let tracker: Vec<MotRow> = (1..=4)
///     .map(|t| MotRow::new(t, if t < 3 { 5 } else { 8 }, 0.0, 0.0, 10.0, 10.0))
///     .collect();
/// assert_eq!(
///     id_switches(&gt, &tracker, None)?,
///     [IdSwitch { frame: 3, gt_id: 1, from: 5, to: 8 }]
/// );
/// # Ok::<(), motdetr_metrics::MetricsError>(())
/// ```
pub fn id_switches(
    gt_rows: &[MotRow],
    tracker_rows: &[MotRow],
    num_frames: Option<usize>,
) -> Result<Vec<IdSwitch>, MetricsError> {
    let data = SequenceData::from_rows(gt_rows, tracker_rows, num_frames)?;
    let (_, switches) = eval_sequence_switches(&data)?;
    // `SequenceData` numbers ids by rank among the distinct ids (GT rows whose `conf`
    // truncates to 0 dropped first, as it does), so the sorted distinct ids map them back.
    let distinct = |rows: &mut dyn Iterator<Item = i64>| {
        let mut ids: Vec<i64> = rows.collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    };
    let gt_ids = distinct(
        &mut gt_rows
            .iter()
            .filter(|r| r.conf.trunc() != 0.0)
            .map(|r| r.id),
    );
    let tracker_ids = distinct(&mut tracker_rows.iter().map(|r| r.id));
    Ok(switches
        .into_iter()
        .map(|s| IdSwitch {
            frame: s.frame as u32 + 1,
            gt_id: gt_ids[s.gt as usize],
            from: tracker_ids[s.from as usize],
            to: tracker_ids[s.to as usize],
        })
        .collect())
}

fn eval_sequence_impl(
    data: &SequenceData,
    mut switches: Option<&mut Vec<LabelledSwitch>>,
) -> Result<ClearResult, MetricsError> {
    // Early returns: TrackEval sets only these fields (MOTA, CLR_Frames, ... stay 0).
    if data.num_tracker_dets == 0 {
        return Ok(ClearResult {
            fn_: data.num_gt_dets as u64,
            ml: data.num_gt_ids as u64,
            mlr: 1.0,
            ..Default::default()
        });
    }
    if data.num_gt_dets == 0 {
        return Ok(ClearResult {
            fp: data.num_tracker_dets as u64,
            mlr: 1.0,
            ..Default::default()
        });
    }

    let num_gt_ids = data.num_gt_ids;
    let mut gt_id_count = vec![0u64; num_gt_ids];
    let mut gt_matched_count = vec![0u64; num_gt_ids];
    let mut gt_frag_count = vec![0u64; num_gt_ids];
    // Last tracker id matched to each GT, in any earlier frame (for IDSW) ...
    let mut prev_tracker_id: Vec<Option<u32>> = vec![None; num_gt_ids];
    // ... and in the previous processed frame only (for matching and Frag).
    let mut prev_timestep_tracker_id: Vec<Option<u32>> = vec![None; num_gt_ids];
    // GTs set in `prev_timestep_tracker_id`, to reset it without an O(num_gt_ids) sweep.
    let mut prev_timestep_set: Vec<u32> = Vec::new();

    let mut r = ClearResult::default();
    let mut edges: Vec<Edge> = Vec::new();
    let mut edge_iou: Vec<f64> = Vec::new();
    let mut matched_now: Vec<(u32, u32)> = Vec::new();
    let mut matcher = Matcher::default();
    let mut assigned = Vec::new();
    for (t, frame) in data.frames.iter().enumerate() {
        let (n, m) = (frame.gt_ids.len(), frame.tracker_ids.len());
        if n == 0 {
            r.fp += m as u64;
            continue;
        }
        if m == 0 {
            r.fn_ += n as u64;
            for &g in &frame.gt_ids {
                gt_id_count[g as usize] += 1;
            }
            continue;
        }

        // Score 1000 * [continues the previous frame's match] + IoU, for IoU >= 0.5 - eps
        // (every other entry scores 0).
        edges.clear();
        edge_iou.clear();
        for o in &frame.overlaps {
            let (i, j, sim) = (o.gt as usize, o.tracker as usize, o.iou);
            if sim >= THRESHOLD - EPS {
                let continues = prev_timestep_tracker_id[frame.gt_ids[i] as usize]
                    == Some(frame.tracker_ids[j]);
                edges.push((i, j, 1000.0 * (continues as u8 as f64) + sim));
                edge_iou.push(sim);
            }
        }
        // The pairs SciPy's maximising assignment gives a positive score: TrackEval
        // keeps exactly those (`score > eps`; scores are 0 or >= 0.5 - eps).
        matcher.positive_pairs(&edges, n, m, &mut assigned)?;

        matched_now.clear();
        let mut frame_motp = 0.0;
        for &(i, j) in &assigned {
            let (g, k) = (frame.gt_ids[i], frame.tracker_ids[j]);
            if let Some(p) = prev_tracker_id[g as usize].filter(|&p| p != k) {
                r.idsw += 1;
                if let Some(s) = switches.as_deref_mut() {
                    s.push(LabelledSwitch {
                        frame: t,
                        gt: g,
                        from: p,
                        to: k,
                    });
                }
            }
            matched_now.push((g, k));
            // Python's `sum()` over the frame's matches, then added.
            let e = edges
                .binary_search_by(|&(a, b, _)| (a, b).cmp(&(i, j)))
                .expect("assigned pairs are edges");
            frame_motp += edge_iou[e];
        }

        for &g in &frame.gt_ids {
            gt_id_count[g as usize] += 1;
        }
        for &(g, k) in &matched_now {
            gt_matched_count[g as usize] += 1;
            prev_tracker_id[g as usize] = Some(k);
            // A fragment starts where a GT was not tracked in the previous processed frame.
            if prev_timestep_tracker_id[g as usize].is_none() {
                gt_frag_count[g as usize] += 1;
            }
        }
        for &g in &prev_timestep_set {
            prev_timestep_tracker_id[g as usize] = None;
        }
        prev_timestep_set.clear();
        for &(g, k) in &matched_now {
            prev_timestep_tracker_id[g as usize] = Some(k);
            prev_timestep_set.push(g);
        }

        let num_matches = matched_now.len() as u64;
        r.tp += num_matches;
        r.fn_ += n as u64 - num_matches;
        r.fp += m as u64 - num_matches;
        if num_matches > 0 {
            r.motp_sum += frame_motp;
        }
    }

    for g in 0..num_gt_ids {
        if gt_id_count[g] == 0 {
            continue;
        }
        let ratio = gt_matched_count[g] as f64 / gt_id_count[g] as f64;
        if ratio > 0.8 {
            r.mt += 1;
        } else if ratio >= 0.2 {
            r.pt += 1;
        }
    }
    r.ml = num_gt_ids as u64 - r.mt - r.pt;
    r.frag = gt_frag_count
        .iter()
        .filter(|&&c| c > 0)
        .map(|c| c - 1)
        .sum();
    r.frames = data.num_frames() as u64;
    Ok(r.with_final_fields())
}

/// Combines sequences (TrackEval `CLEAR.combine_sequences`): counts and
/// `MOTP_sum` summed, every ratio recomputed.
pub fn combine_sequences(all: &[ClearResult]) -> ClearResult {
    let mut c = ClearResult::default();
    for r in all {
        c.tp += r.tp;
        c.fn_ += r.fn_;
        c.fp += r.fp;
        c.idsw += r.idsw;
        c.mt += r.mt;
        c.pt += r.pt;
        c.ml += r.ml;
        c.frag += r.frag;
        c.frames += r.frames;
        c.motp_sum += r.motp_sum;
    }
    c.with_final_fields()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motchallenge::MotRow;

    fn eval(gt: &[MotRow], tr: &[MotRow]) -> ClearResult {
        eval_sequence(&SequenceData::from_rows(gt, tr, None).unwrap()).unwrap()
    }

    fn track(id: i64, frames: impl IntoIterator<Item = u32>, x: f64) -> Vec<MotRow> {
        frames
            .into_iter()
            .map(|t| MotRow::new(t, id, x, 0.0, 10.0, 10.0))
            .collect()
    }

    #[test]
    fn perfect_tracking() {
        let gt = [track(1, 1..=10, 0.0), track(2, 1..=10, 50.0)].concat();
        let tr = [track(7, 1..=10, 0.0), track(9, 1..=10, 50.0)].concat();
        let r = eval(&gt, &tr);
        assert_eq!(
            (r.tp, r.fn_, r.fp, r.idsw, r.mt, r.frag),
            (20, 0, 0, 0, 2, 0)
        );
        assert_eq!((r.mota, r.motp, r.clr_f1, r.frames), (1.0, 1.0, 1.0, 10));
    }

    #[test]
    fn id_switch_after_a_gap_still_counts() {
        // GT 1 is matched by id 5, vanishes for frames 4-6, comes back matched by id 6.
        let gt = [track(1, (1..=3).chain(7..=9), 0.0)].concat();
        let tr = [track(5, 1..=3, 0.0), track(6, 7..=9, 0.0)].concat();
        let r = eval(&gt, &tr);
        assert_eq!(r.idsw, 1);
        // Frames 4-6 have no boxes at all: skipped, but the GT's absence from
        // processed frames... there are none, so the match simply continues: no Frag.
        assert_eq!(r.frag, 0);
        assert_eq!(r.mota, (6.0 - 0.0 - 1.0) / 6.0);
        assert_eq!(r.motal, (6.0 - 0.0 - 0.0) / 6.0); // log10(1) = 0
    }

    #[test]
    fn switches_are_listed_one_by_one_with_the_rows_ids() {
        // GT 10 is tracked by 5, lost, then tracked by 6 (a switch after a gap); GT 20 by
        // 7, then 5 (5 is free again), then 7 again: two switches. GT 30 is never switched.
        let gt = [
            track(10, 1..=6, 0.0),
            track(20, 1..=6, 100.0),
            track(30, 1..=6, 200.0),
        ]
        .concat();
        let tr = [
            track(5, 1..=2, 0.0),
            track(6, 5..=6, 0.0),
            track(7, 1..=2, 100.0),
            track(5, 3..=4, 100.0),
            track(7, 5..=6, 100.0),
            track(-3, 1..=6, 200.0),
        ]
        .concat();
        let switches = id_switches(&gt, &tr, None).unwrap();
        let sw = |frame, gt_id, from, to| IdSwitch {
            frame,
            gt_id,
            from,
            to,
        };
        assert_eq!(
            switches,
            [sw(3, 20, 7, 5), sw(5, 10, 5, 6), sw(5, 20, 5, 7)]
        );
        assert_eq!(eval(&gt, &tr).idsw, switches.len() as u64);
        // Zero-marked GT rows are dropped before relabelling; the ids still map back.
        let mut gt0 = gt.clone();
        gt0.push(MotRow {
            conf: 0.0,
            ..MotRow::new(1, 1, 400.0, 0.0, 10.0, 10.0)
        });
        assert_eq!(id_switches(&gt0, &tr, None).unwrap(), switches);
        // No tracker rows or no GT rows: no switches (TrackEval's early returns).
        assert!(id_switches(&gt, &[], None).unwrap().is_empty());
        assert!(id_switches(&[], &tr, None).unwrap().is_empty());
    }

    #[test]
    fn the_benchmark_generators_switches_sum_to_its_idsw() {
        let mut total = 0;
        let config = crate::benchmark::DatasetConfig {
            sequences: 4,
            frames: 200,
            objects: 10,
            ..Default::default()
        };
        for s in 0..config.sequences {
            let (gt, tr) = crate::benchmark::generate_sequence(&config, s);
            let data = SequenceData::from_rows(&gt, &tr, None).unwrap();
            let (r, labelled) = eval_sequence_switches(&data).unwrap();
            assert_eq!(r, eval_sequence(&data).unwrap());
            let switches = id_switches(&gt, &tr, None).unwrap();
            assert_eq!(switches.len() as u64, r.idsw);
            assert_eq!(labelled.len(), switches.len());
            assert!(switches.windows(2).all(|w| w[0].frame <= w[1].frame));
            total += r.idsw;
        }
        assert!(total > 0, "the generator makes switches");
    }

    #[test]
    fn fragments_and_mostly_tracked_boundaries() {
        // GT 1 present 10 frames; tracked in 1-4 and 7-10 (8/10 = 0.8: PT, not MT), 2 fragments.
        // Another GT keeps the frames 5-6 processed.
        let gt = [track(1, 1..=10, 0.0), track(2, 1..=10, 100.0)].concat();
        let tr = [
            track(3, (1..=4).chain(7..=10), 0.0),
            track(4, 1..=10, 100.0),
        ]
        .concat();
        let r = eval(&gt, &tr);
        assert_eq!((r.mt, r.pt, r.ml), (1, 1, 0));
        assert_eq!(r.frag, 1);
        assert_eq!((r.tp, r.fn_, r.idsw), (18, 2, 0));
    }

    #[test]
    fn continuation_beats_higher_iou() {
        // Frame 1: GT at x=0 matched to id 1 (IoU 1). Frame 2: id 2 fits perfectly,
        // id 1 only with IoU 0.6; the continued id wins, so no IDSW.
        let gt = track(1, 1..=2, 0.0);
        let mut tr = track(1, 1..=1, 0.0);
        tr.push(MotRow::new(2, 1, 2.5, 0.0, 10.0, 10.0));
        tr.push(MotRow::new(2, 2, 0.0, 0.0, 10.0, 10.0));
        let r = eval(&gt, &tr);
        assert_eq!((r.tp, r.fp, r.idsw), (2, 1, 0));
        assert!((r.motp_sum - (1.0 + 7.5 / 12.5)).abs() < 1e-15);
    }

    #[test]
    fn early_returns_and_combine() {
        let gt = track(1, 1..=5, 0.0);
        let no_tr = eval(&gt, &[]);
        assert_eq!(
            (no_tr.fn_, no_tr.ml, no_tr.mlr, no_tr.mota, no_tr.frames),
            (5, 1, 1.0, 0.0, 0)
        );
        let no_gt = eval(&[], &gt);
        assert_eq!((no_gt.fp, no_gt.mlr, no_gt.mota), (5, 1.0, 0.0));
        let c = combine_sequences(&[no_gt]);
        assert_eq!((c.mota, c.mlr), (-5.0, 0.0));
        let c = combine_sequences(&[no_tr.clone(), eval(&gt, &gt)]);
        assert_eq!(
            (c.tp, c.fn_, c.ml, c.mt, c.mota, c.mlr),
            (5, 5, 1, 1, 0.5, 0.5)
        );
    }
}

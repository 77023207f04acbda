//! HOTA (Luiten et al., IJCV 2021), exactly as TrackEval's `metrics/hota.py`.
//!
//! Per sequence: one Hungarian matching per frame, on `A[g, k] * IoU` where `A`
//! is the global alignment score of the two ids over the whole sequence, shared
//! by all 19 localisation thresholds `alpha`; a matched pair is a TP at `alpha`
//! when `IoU >= alpha - eps`. Detection scores (DetA, DetRe, DetPr) come from the
//! TP/FN/FP counts, association scores (AssA, AssRe, AssPr) from how often each
//! matched pair co-occurs against each id's whole length.
//!
//! Combining sequences sums the counts and takes TP-weighted means of the
//! association scores; it is **not** the mean of the sequences' HOTA.

use crate::error::MetricsError;
use crate::id_hash::IdMap;
use crate::matching::{Edge, Matcher};
use crate::numeric::{mean, sparse_pairwise_sum};
use crate::sequence::Frame;
use crate::sequence::SequenceData;

/// Number of localisation thresholds.
pub const NUM_ALPHAS: usize = 19;

/// `np.arange(0.05, 0.99, 0.05)` bit for bit (NumPy fills `start + i * delta`
/// with `delta = (start + step) - start`; several values are not the "nice"
/// decimal, e.g. `0.15000000000000002`).
pub const ALPHAS: [f64; NUM_ALPHAS] = [
    0.05,
    0.1,
    0.15000000000000002,
    0.2,
    0.25,
    0.3,
    0.35000000000000003,
    0.4,
    0.45,
    0.5,
    0.55,
    0.6000000000000001,
    0.6500000000000001,
    0.7000000000000001,
    0.7500000000000001,
    0.8,
    0.8500000000000001,
    0.9000000000000001,
    0.9500000000000001,
];

const EPS: f64 = f64::EPSILON;

/// A matched pair is a TP at alpha `a` when `IoU >= THRESHOLDS[a]` (`alpha - eps`).
const THRESHOLDS: [f64; NUM_ALPHAS] = {
    let mut t = [0.0; NUM_ALPHAS];
    let mut a = 0;
    while a < NUM_ALPHAS {
        t[a] = ALPHAS[a] - EPS;
        a += 1;
    }
    t
};

type PerAlpha = [f64; NUM_ALPHAS];

/// HOTA of one sequence or of combined sequences: every array is indexed by alpha.
#[derive(Debug, Clone, PartialEq)]
pub struct HotaResult {
    pub tp: [u64; NUM_ALPHAS],
    pub fn_: [u64; NUM_ALPHAS],
    pub fp: [u64; NUM_ALPHAS],
    pub hota: PerAlpha,
    pub det_a: PerAlpha,
    pub ass_a: PerAlpha,
    pub det_re: PerAlpha,
    pub det_pr: PerAlpha,
    pub ass_re: PerAlpha,
    pub ass_pr: PerAlpha,
    pub loc_a: PerAlpha,
    /// Open-World Tracking Accuracy, `sqrt(DetRe * AssA)`.
    pub owta: PerAlpha,
}

impl HotaResult {
    fn from_counts(
        tp: [u64; NUM_ALPHAS],
        fn_: [u64; NUM_ALPHAS],
        fp: [u64; NUM_ALPHAS],
        ass_a: PerAlpha,
        ass_re: PerAlpha,
        ass_pr: PerAlpha,
        loc_a: PerAlpha,
    ) -> Self {
        // TrackEval's `_compute_final_fields`.
        let mut r = Self {
            tp,
            fn_,
            fp,
            hota: [0.0; NUM_ALPHAS],
            det_a: [0.0; NUM_ALPHAS],
            ass_a,
            det_re: [0.0; NUM_ALPHAS],
            det_pr: [0.0; NUM_ALPHAS],
            ass_re,
            ass_pr,
            loc_a,
            owta: [0.0; NUM_ALPHAS],
        };
        for a in 0..NUM_ALPHAS {
            let (tp, fn_, fp) = (tp[a] as f64, fn_[a] as f64, fp[a] as f64);
            r.det_re[a] = tp / (tp + fn_).max(1.0);
            r.det_pr[a] = tp / (tp + fp).max(1.0);
            r.det_a[a] = tp / (tp + fn_ + fp).max(1.0);
            r.hota[a] = (r.det_a[a] * r.ass_a[a]).sqrt();
            r.owta[a] = (r.det_re[a] * r.ass_a[a]).sqrt();
        }
        r
    }

    /// Mean over the alphas of one per-alpha array (what TrackEval reports).
    pub fn mean(values: &PerAlpha) -> f64 {
        mean(values)
    }

    /// `HOTA(0)`: HOTA at the first alpha (0.05).
    pub fn hota_0(&self) -> f64 {
        self.hota[0]
    }

    /// `LocA(0)`: LocA at the first alpha (0.05).
    pub fn loc_a_0(&self) -> f64 {
        self.loc_a[0]
    }

    /// `HOTALocA(0)` = `HOTA(0) * LocA(0)`.
    pub fn hota_loc_a_0(&self) -> f64 {
        self.hota_0() * self.loc_a_0()
    }
}

/// Sparse per-(GT id, tracker id) statistics: only pairs that ever overlap,
/// numbered in first-seen order ("slots"), one array per field.
///
/// TrackEval keeps dense `[num_gt_ids, num_tracker_ids]` matrices; pairs that
/// never overlap hold zeros there and contribute nothing, so keeping only the
/// overlapping pairs gives the same numbers with memory linear in the overlaps.
/// Separate arrays keep the per-frame lookups (alignment only) cache-friendly.
struct PairTable {
    index: PairIndex,
    gt_id: Vec<u32>,
    tracker_id: Vec<u32>,
    /// Sum over frames of the per-frame normalised IoU (`potential_matches_count`).
    potential: Vec<f64>,
    /// Global alignment score `A`.
    alignment: Vec<f64>,
    /// `matches_counts[a]`: frames where the pair is a TP at alpha `a`.
    matches: Vec<[u32; NUM_ALPHAS]>,
}

/// Pair `(g, k)` -> slot: a dense `[num_gt_ids, num_tracker_ids]` table when
/// that is small (direct indexing, the common case), a hash map otherwise.
enum PairIndex {
    Dense {
        num_tracker_ids: usize,
        slots: Vec<u32>,
    },
    Sparse(IdMap<u64, u32>),
}

/// Largest dense pair index (entries of 4 bytes: 16 MiB).
const MAX_DENSE_PAIRS: usize = 1 << 22;

impl PairTable {
    fn new(num_gt_ids: usize, num_tracker_ids: usize) -> Self {
        let index = match num_gt_ids.checked_mul(num_tracker_ids) {
            Some(n) if n <= MAX_DENSE_PAIRS => PairIndex::Dense {
                num_tracker_ids,
                slots: vec![u32::MAX; n],
            },
            _ => PairIndex::Sparse(IdMap::default()),
        };
        Self {
            index,
            gt_id: Vec::new(),
            tracker_id: Vec::new(),
            potential: Vec::new(),
            alignment: Vec::new(),
            matches: Vec::new(),
        }
    }

    /// The slot of pair `(g, k)`, created (zeroed) on first sight.
    fn slot(&mut self, g: u32, k: u32) -> usize {
        let next = self.gt_id.len() as u32;
        let slot = match &mut self.index {
            PairIndex::Dense {
                num_tracker_ids,
                slots,
            } => {
                let s = &mut slots[g as usize * *num_tracker_ids + k as usize];
                if *s == u32::MAX {
                    *s = next;
                }
                *s
            }
            PairIndex::Sparse(map) => *map.entry(((g as u64) << 32) | k as u64).or_insert(next),
        };
        if slot == next {
            self.gt_id.push(g);
            self.tracker_id.push(k);
            self.potential.push(0.0);
        }
        slot as usize
    }
}

/// `(S.sum(0), S.sum(1))` of a frame's IoU matrix `S`, in NumPy's summation
/// order (see [`crate::numeric`]): rows by the pairwise sum, columns row by row
/// (or pairwise when there is a single column).
fn frame_sums(
    frame: &Frame,
    row_buf: &mut Vec<(usize, f64)>,
    col_sums: &mut Vec<f64>,
    row_sums: &mut Vec<f64>,
) {
    let (n, m) = (frame.gt_ids.len(), frame.tracker_ids.len());
    row_sums.clear();
    row_sums.resize(n, 0.0);
    col_sums.clear();
    col_sums.resize(m, 0.0);
    let mut start = 0;
    while start < frame.overlaps.len() {
        let i = frame.overlaps[start].gt;
        row_buf.clear();
        let mut end = start;
        while end < frame.overlaps.len() && frame.overlaps[end].gt == i {
            row_buf.push((
                frame.overlaps[end].tracker as usize,
                frame.overlaps[end].iou,
            ));
            end += 1;
        }
        row_sums[i as usize] = sparse_pairwise_sum(row_buf, 0, m);
        start = end;
    }
    if m == 1 {
        row_buf.clear();
        row_buf.extend(frame.overlaps.iter().map(|o| (o.gt as usize, o.iou)));
        col_sums[0] = sparse_pairwise_sum(row_buf, 0, n);
    } else {
        for o in &frame.overlaps {
            col_sums[o.tracker as usize] += o.iou;
        }
    }
}

/// HOTA of one sequence (TrackEval `HOTA.eval_sequence`).
pub fn eval_sequence(data: &SequenceData) -> Result<HotaResult, MetricsError> {
    let zero = [0u64; NUM_ALPHAS];
    // Early returns: an empty side makes every box of the other side a miss / FP;
    // LocA is 1 there, as in TrackEval.
    if data.num_tracker_dets == 0 || data.num_gt_dets == 0 {
        let (fn_, fp) = if data.num_tracker_dets == 0 {
            ([data.num_gt_dets as u64; NUM_ALPHAS], zero)
        } else {
            (zero, [data.num_tracker_dets as u64; NUM_ALPHAS])
        };
        return Ok(HotaResult::from_counts(
            zero,
            fn_,
            fp,
            [0.0; NUM_ALPHAS],
            [0.0; NUM_ALPHAS],
            [0.0; NUM_ALPHAS],
            [1.0; NUM_ALPHAS],
        ));
    }

    let mut gt_id_count = vec![0.0f64; data.num_gt_ids];
    let mut tracker_id_count = vec![0.0f64; data.num_tracker_ids];
    let mut pairs = PairTable::new(data.num_gt_ids, data.num_tracker_ids);
    // Slot of every non-zero IoU entry, frame by frame in row-major order, so that
    // pass 2 finds its pairs without hashing again.
    let mut entry_slots: Vec<u32> = Vec::new();
    let (mut row_buf, mut col_sums, mut row_sums) = (Vec::new(), Vec::new(), Vec::new());

    // Pass 1: accumulate the normalised similarity of every pair over all frames.
    for frame in &data.frames {
        let (n, m) = (frame.gt_ids.len(), frame.tracker_ids.len());
        for &g in &frame.gt_ids {
            gt_id_count[g as usize] += 1.0;
        }
        for &k in &frame.tracker_ids {
            tracker_id_count[k as usize] += 1.0;
        }
        if n == 0 || m == 0 {
            continue;
        }
        // `S.sum(0)` / `S.sum(1)` in NumPy's order, from the non-zero entries.
        frame_sums(frame, &mut row_buf, &mut col_sums, &mut row_sums);
        // Zero IoUs add exactly 0 in TrackEval: only the non-zero entries matter.
        for o in &frame.overlaps {
            let (i, j, sij) = (o.gt as usize, o.tracker as usize, o.iou);
            let denom = (col_sums[j] + row_sums[i]) - sij;
            let sim_iou = if denom > EPS { sij / denom } else { 0.0 };
            let slot = pairs.slot(frame.gt_ids[i], frame.tracker_ids[j]);
            pairs.potential[slot] += sim_iou;
            entry_slots.push(slot as u32);
        }
    }
    // Global alignment score A = potential / (gt_count + tracker_count - potential).
    pairs.alignment = (0..pairs.potential.len())
        .map(|p| {
            let gc = gt_id_count[pairs.gt_id[p] as usize];
            let tc = tracker_id_count[pairs.tracker_id[p] as usize];
            pairs.potential[p] / ((gc + tc) - pairs.potential[p])
        })
        .collect();
    pairs.matches = vec![[0; NUM_ALPHAS]; pairs.potential.len()];

    // Pass 2: one matching per frame, scored for every alpha.
    let mut tp = [0u64; NUM_ALPHAS];
    let mut fn_ = [0u64; NUM_ALPHAS];
    let mut fp = [0u64; NUM_ALPHAS];
    let mut loc_sum = [0.0f64; NUM_ALPHAS];
    let mut edges: Vec<Edge> = Vec::new();
    // Per edge: its IoU and pair-table slot.
    let mut edge_info: Vec<(f64, usize)> = Vec::new();
    let mut matcher = Matcher::default();
    let mut matched = Vec::new();
    let mut next_entry = 0;
    for frame in &data.frames {
        let (n, m) = (frame.gt_ids.len(), frame.tracker_ids.len());
        if n == 0 {
            fp.iter_mut().for_each(|v| *v += m as u64);
            continue;
        }
        if m == 0 {
            fn_.iter_mut().for_each(|v| *v += n as u64);
            continue;
        }
        // Positive scores A * IoU (zero IoU gives zero score), with each entry's pair slot.
        edges.clear();
        edge_info.clear();
        for o in &frame.overlaps {
            let (i, j, sij) = (o.gt as usize, o.tracker as usize, o.iou);
            let slot = entry_slots[next_entry] as usize;
            next_entry += 1;
            let w = pairs.alignment[slot] * sij;
            if w > 0.0 {
                edges.push((i, j, w));
                edge_info.push((sij, slot));
            }
        }
        // The pairs that SciPy's maximising assignment gives a positive score; only
        // those can pass an alpha threshold.
        matcher.positive_pairs(&edges, n, m, &mut matched)?;
        // A matched pair is a TP for the first `level` alphas (thresholds increase).
        // Per alpha, the frame's IoUs are added in row order, then to the total, as
        // Python's `sum()` and `+=` do in TrackEval.
        let mut num_matches = [0u64; NUM_ALPHAS];
        let mut frame_loc = [0.0f64; NUM_ALPHAS];
        for &(i, j) in &matched {
            let e = edges
                .binary_search_by(|&(a, b, _)| (a, b).cmp(&(i, j)))
                .expect("matched pairs are edges");
            let (sij, slot) = edge_info[e];
            let level = THRESHOLDS.iter().take_while(|&&thr| sij >= thr).count();
            if level == 0 {
                continue;
            }
            for a in 0..level {
                num_matches[a] += 1;
                frame_loc[a] += sij;
            }
            for c in &mut pairs.matches[slot][..level] {
                *c += 1;
            }
        }
        for a in 0..NUM_ALPHAS {
            tp[a] += num_matches[a];
            fn_[a] += n as u64 - num_matches[a];
            fp[a] += m as u64 - num_matches[a];
            if num_matches[a] > 0 {
                loc_sum[a] += frame_loc[a];
            }
        }
    }

    // Association scores, averaged over TPs.
    let mut ass_a = [0.0; NUM_ALPHAS];
    let mut ass_re = [0.0; NUM_ALPHAS];
    let mut ass_pr = [0.0; NUM_ALPHAS];
    let mut loc_a = [0.0; NUM_ALPHAS];
    for a in 0..NUM_ALPHAS {
        let (mut sa, mut sr, mut sp) = (0.0, 0.0, 0.0);
        for p in 0..pairs.matches.len() {
            let mc = pairs.matches[p][a] as f64;
            if mc == 0.0 {
                continue;
            }
            let gc = gt_id_count[pairs.gt_id[p] as usize];
            let tc = tracker_id_count[pairs.tracker_id[p] as usize];
            sa += mc * (mc / ((gc + tc) - mc).max(1.0));
            sr += mc * (mc / gc.max(1.0));
            sp += mc * (mc / tc.max(1.0));
        }
        let tp_a = (tp[a] as f64).max(1.0);
        ass_a[a] = sa / tp_a;
        ass_re[a] = sr / tp_a;
        ass_pr[a] = sp / tp_a;
        loc_a[a] = loc_sum[a].max(1e-10) / (tp[a] as f64).max(1e-10);
    }
    Ok(HotaResult::from_counts(
        tp, fn_, fp, ass_a, ass_re, ass_pr, loc_a,
    ))
}

/// Combines sequences (TrackEval `HOTA.combine_sequences`): counts summed, AssA /
/// AssRe / AssPr / LocA weighted by each sequence's `HOTA_TP`, the rest recomputed.
pub fn combine_sequences(all: &[HotaResult]) -> HotaResult {
    let mut tp = [0u64; NUM_ALPHAS];
    let mut fn_ = [0u64; NUM_ALPHAS];
    let mut fp = [0u64; NUM_ALPHAS];
    for r in all {
        for a in 0..NUM_ALPHAS {
            tp[a] += r.tp[a];
            fn_[a] += r.fn_[a];
            fp[a] += r.fp[a];
        }
    }
    let weighted = |field: fn(&HotaResult) -> &PerAlpha| {
        let mut out = [0.0; NUM_ALPHAS];
        for a in 0..NUM_ALPHAS {
            let mut s = 0.0;
            for r in all {
                s += field(r)[a] * r.tp[a] as f64;
            }
            out[a] = s / (tp[a] as f64).max(1.0);
        }
        out
    };
    let ass_re = weighted(|r| &r.ass_re);
    let ass_pr = weighted(|r| &r.ass_pr);
    let ass_a = weighted(|r| &r.ass_a);
    let mut loc_a = [0.0; NUM_ALPHAS];
    for a in 0..NUM_ALPHAS {
        let mut s = 0.0;
        for r in all {
            s += r.loc_a[a] * r.tp[a] as f64;
        }
        loc_a[a] = s.max(1e-10) / (tp[a] as f64).max(1e-10);
    }
    HotaResult::from_counts(tp, fn_, fp, ass_a, ass_re, ass_pr, loc_a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motchallenge::MotRow;

    fn seq(gt: &[MotRow], tr: &[MotRow]) -> SequenceData {
        SequenceData::from_rows(gt, tr, None).unwrap()
    }

    #[test]
    fn frame_sums_match_numpy_dense_order() {
        use crate::numeric::axis_sums;
        use crate::sequence::Overlap;
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        for _ in 0..500 {
            let (n, m) = (rng.random_range(1..30), rng.random_range(1..140));
            let mut overlaps = Vec::new();
            for i in 0..n {
                for j in 0..m {
                    if rng.random::<f64>() < 0.2 {
                        overlaps.push(Overlap {
                            gt: i as u32,
                            tracker: j as u32,
                            iou: rng.random::<f64>(),
                        });
                    }
                }
            }
            let frame = Frame {
                gt_ids: (0..n as u32).collect(),
                tracker_ids: (0..m as u32).collect(),
                overlaps,
            };
            let (mut buf, mut cols, mut rows) = (Vec::new(), Vec::new(), Vec::new());
            frame_sums(&frame, &mut buf, &mut cols, &mut rows);
            let (want_cols, want_rows) = axis_sums(&frame.similarity(), n, m);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&cols), bits(&want_cols));
            assert_eq!(bits(&rows), bits(&want_rows));
        }
    }

    #[test]
    fn alphas_are_numpy_arange() {
        let delta = (0.05f64 + 0.05) - 0.05;
        for (i, &a) in ALPHAS.iter().enumerate() {
            let want = if i == 0 {
                0.05
            } else if i == 1 {
                0.05 + 0.05
            } else {
                0.05 + i as f64 * delta
            };
            assert_eq!(a.to_bits(), want.to_bits(), "alpha {i}");
        }
    }

    #[test]
    fn identical_tracks_score_one() {
        let gt: Vec<MotRow> = (1..=5)
            .map(|t| MotRow::new(t, 1, t as f64, 0.0, 10.0, 10.0))
            .collect();
        let tr: Vec<MotRow> = gt.iter().map(|r| MotRow { id: 77, ..*r }).collect();
        let r = eval_sequence(&seq(&gt, &tr)).unwrap();
        assert!(r.hota.iter().all(|&v| (v - 1.0).abs() < 1e-15));
        assert_eq!(r.tp, [5; NUM_ALPHAS]);
        assert_eq!(r.loc_a, [1.0; NUM_ALPHAS]);
    }

    #[test]
    fn half_overlap_counts_up_to_alpha_half() {
        // IoU exactly 0.5 in every frame: TP for alpha <= 0.5, FN+FP above.
        let gt: Vec<MotRow> = (1..=4)
            .map(|t| MotRow::new(t, 1, 0.0, 0.0, 10.0, 10.0))
            .collect();
        let tr: Vec<MotRow> = (1..=4)
            .map(|t| MotRow::new(t, 2, 0.0, 0.0, 10.0, 5.0))
            .collect();
        let r = eval_sequence(&seq(&gt, &tr)).unwrap();
        for (a, &alpha) in ALPHAS.iter().enumerate() {
            let hit = alpha <= 0.5;
            assert_eq!(r.tp[a], if hit { 4 } else { 0 }, "alpha {alpha}");
            assert_eq!(r.loc_a[a], if hit { 0.5 } else { 1.0 });
            assert_eq!(r.ass_a[a], if hit { 1.0 } else { 0.0 });
        }
        assert!((HotaResult::mean(&r.hota) - 10.0 / 19.0).abs() < 1e-15);
    }

    #[test]
    fn id_switch_halves_association() {
        // One GT of 4 frames tracked by id 1 then id 2: AssA = 2 * (2/(4+2-2)) * 2 / 4 = 0.5.
        let gt: Vec<MotRow> = (1..=4)
            .map(|t| MotRow::new(t, 1, 0.0, 0.0, 10.0, 10.0))
            .collect();
        let tr: Vec<MotRow> = (1..=4)
            .map(|t| MotRow::new(t, if t <= 2 { 1 } else { 2 }, 0.0, 0.0, 10.0, 10.0))
            .collect();
        let r = eval_sequence(&seq(&gt, &tr)).unwrap();
        assert_eq!(r.ass_a[0], 0.5);
        assert_eq!(r.ass_re[0], 0.5);
        assert_eq!(r.ass_pr[0], 1.0);
        assert_eq!(r.det_a[0], 1.0);
        assert_eq!(r.hota[0], 0.5f64.sqrt());
    }

    #[test]
    fn empty_sides_and_combine() {
        let gt = [
            MotRow::new(1, 1, 0.0, 0.0, 1.0, 1.0),
            MotRow::new(2, 1, 0.0, 0.0, 1.0, 1.0),
        ];
        let no_tr = eval_sequence(&seq(&gt, &[])).unwrap();
        assert_eq!(no_tr.fn_, [2; NUM_ALPHAS]);
        assert_eq!(no_tr.loc_a, [1.0; NUM_ALPHAS]);
        let no_gt = eval_sequence(&seq(&[], &gt)).unwrap();
        assert_eq!(no_gt.fp, [2; NUM_ALPHAS]);
        let perfect = eval_sequence(&seq(&gt, &gt)).unwrap();
        let c = combine_sequences(&[no_tr, perfect.clone(), no_gt]);
        assert_eq!(c.tp, [2; NUM_ALPHAS]);
        assert_eq!(c.det_a, [2.0 / 6.0; NUM_ALPHAS]);
        assert_eq!(c.ass_a, [1.0; NUM_ALPHAS]);
        assert_eq!(combine_sequences(std::slice::from_ref(&perfect)), perfect);
        assert_eq!(combine_sequences(&[]).loc_a, [1.0; NUM_ALPHAS]);
    }
}

//! Identity metrics (Ristani et al. 2016), exactly as TrackEval's `metrics/identity.py`.
//!
//! One global one-to-one assignment between GT ids and tracker ids for the whole
//! sequence, minimising `IDFN + IDFP`; each id may also stay unassigned (a dummy
//! node). A pair's boxes count as an identity TP in every frame where their IoU
//! is at least 0.5 (no epsilon, unlike CLEAR).
//!
//! TrackEval builds a dense `(num_gt_ids + num_tracker_ids)`-square cost matrix
//! for this; every optimal solution of it has the same IDFN and IDFP (see
//! `max_weight_matching`), so we solve the equivalent problem on the connected
//! components of the overlap graph, and keep TrackEval's construction as the
//! test reference. The overlap graph is built sparsely, from the IoU >= 0.5 pairs
//! of the frames: memory grows with the overlaps, not with `num_gt_ids *
//! num_tracker_ids` (a dense count matrix asked for 80 GB at 100,000 ids each).

use motdetr_geometry::linear_sum_assignment;

use crate::error::MetricsError;
use crate::sequence::SequenceData;

/// IoU threshold for an identity match.
pub const THRESHOLD: f64 = 0.5;

/// Cost that keeps an id off another id's dummy node (TrackEval's value).
#[cfg(test)]
const FORBIDDEN: f64 = 1e10;

/// Identity metrics of one sequence or of combined sequences.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IdentityResult {
    pub idtp: u64,
    pub idfn: u64,
    pub idfp: u64,
    pub idf1: f64,
    pub idr: f64,
    pub idp: f64,
}

impl IdentityResult {
    fn from_counts(idtp: u64, idfn: u64, idfp: u64) -> Self {
        let (tp, fn_, fp) = (idtp as f64, idfn as f64, idfp as f64);
        Self {
            idtp,
            idfn,
            idfp,
            idr: tp / (tp + fn_).max(1.0),
            idp: tp / (tp + fp).max(1.0),
            idf1: tp / (tp + 0.5 * fp + 0.5 * fn_).max(1.0),
        }
    }
}

/// Identity metrics of one sequence (TrackEval `Identity.eval_sequence`).
pub fn eval_sequence(data: &SequenceData) -> Result<IdentityResult, MetricsError> {
    if data.num_tracker_dets == 0 {
        return Ok(IdentityResult::from_counts(0, data.num_gt_dets as u64, 0));
    }
    if data.num_gt_dets == 0 {
        return Ok(IdentityResult::from_counts(
            0,
            0,
            data.num_tracker_dets as u64,
        ));
    }
    let (ng, nt) = (data.num_gt_ids, data.num_tracker_ids);

    // One `(g << 32) | k` key per frame where GT g and tracker k overlap with
    // IoU >= 0.5; sorted and counted, they are the non-zero entries of TrackEval's
    // `potential_matches_count`, in its row-major order.
    let mut keys: Vec<u64> = Vec::new();
    let mut gt_id_count = vec![0.0f64; ng];
    let mut tracker_id_count = vec![0.0f64; nt];
    for frame in &data.frames {
        for o in &frame.overlaps {
            if o.iou >= THRESHOLD {
                let (g, k) = (
                    frame.gt_ids[o.gt as usize],
                    frame.tracker_ids[o.tracker as usize],
                );
                keys.push((g as u64) << 32 | k as u64);
            }
        }
        for &g in &frame.gt_ids {
            gt_id_count[g as usize] += 1.0;
        }
        for &k in &frame.tracker_ids {
            tracker_id_count[k as usize] += 1.0;
        }
    }
    keys.sort_unstable();
    let mut potential: Vec<Potential> = Vec::new();
    for key in keys {
        let (g, k) = ((key >> 32) as u32, key as u32);
        match potential.last_mut() {
            Some(p) if (p.gt, p.tracker) == (g, k) => p.frames += 1.0,
            _ => potential.push(Potential {
                gt: g,
                tracker: k,
                frames: 1.0,
            }),
        }
    }

    let matched = max_weight_matching(&potential, ng, nt)?;
    let num_gt_dets: f64 = gt_id_count.iter().sum();
    let num_tracker_dets: f64 = tracker_id_count.iter().sum();
    let idfn = num_gt_dets - matched;
    let idfp = num_tracker_dets - matched;
    Ok(IdentityResult::from_counts(
        (num_gt_dets - idfn) as u64,
        idfn as u64,
        idfp as u64,
    ))
}

/// A non-zero entry of TrackEval's `potential_matches_count`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Potential {
    gt: u32,
    tracker: u32,
    /// Frames where the pair overlaps with IoU >= 0.5 (an integer, exact in f64).
    frames: f64,
}

/// The largest total `potential` of a one-to-one pairing of GT and tracker ids
/// (`potential`: the non-zero entries, sorted by GT id then tracker id, each pair once).
///
/// TrackEval solves a dense `(ng + nt)`-square assignment (each id paired with
/// another or with its own dummy; [`dense_trackeval_counts`] below builds it). In
/// any of its finite-cost solutions, `IDFN = num_gt_dets - P` and `IDFP =
/// num_tracker_dets - P` where `P` is the summed potential of the real pairs, so
/// minimising `IDFN + IDFP` is maximising `P`, and every optimal solution — however
/// the solver breaks ties — gives the same IDFN and IDFP. We therefore solve the
/// equivalent sparse problem: split the graph of overlapping id pairs into
/// connected components and solve each (small) one exactly. On the benchmark's
/// sequences (~190 GT and ~750 tracker ids) this replaces an O((ng + nt)^3)
/// solve of a 900-square matrix by a few tiny ones. The potentials are integers,
/// so both routes are exact; `tests::sparse_equals_dense_trackeval` checks it.
fn max_weight_matching(potential: &[Potential], ng: usize, nt: usize) -> Result<f64, MetricsError> {
    // Union-find over GT ids 0..ng and tracker ids ng..ng+nt.
    let mut parent: Vec<usize> = (0..ng + nt).collect();
    fn find(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for p in potential {
        let (a, b) = (
            find(&mut parent, p.gt as usize),
            find(&mut parent, ng + p.tracker as usize),
        );
        if a != b {
            parent[a] = b;
        }
    }
    // The pairs grouped by component; stable, so within a component they stay sorted
    // by GT id then tracker id. Ids without a pair take no part (they only ever sit
    // on their dummies).
    let mut by_component: Vec<(usize, Potential)> = potential
        .iter()
        .map(|&p| (find(&mut parent, p.gt as usize), p))
        .collect();
    by_component.sort_by_key(|&(root, _)| root);
    let mut total = 0.0;
    let (mut gts, mut trks, mut weights) = (Vec::new(), Vec::new(), Vec::new());
    for component in by_component.chunk_by(|a, b| a.0 == b.0) {
        // Rows: the component's GT ids ascending; columns: its tracker ids ascending
        // (the matrix the dense construction restricted to the component gives).
        gts.clear();
        gts.extend(component.iter().map(|(_, p)| p.gt));
        gts.dedup();
        trks.clear();
        trks.extend(component.iter().map(|(_, p)| p.tracker));
        trks.sort_unstable();
        trks.dedup();
        weights.clear();
        weights.resize(gts.len() * trks.len(), 0.0);
        let mut row = 0;
        for (_, p) in component {
            while gts[row] != p.gt {
                row += 1;
            }
            let col = trks
                .binary_search(&p.tracker)
                .expect("a tracker id of the component");
            weights[row * trks.len() + col] = p.frames;
        }
        for (r, c) in linear_sum_assignment(&weights, gts.len(), trks.len(), true)? {
            total += weights[r * trks.len() + c];
        }
    }
    Ok(total)
}

/// `(IDFN, IDFP)` from TrackEval's own dense construction, kept as the reference
/// that the sparse solver is tested against.
#[cfg(test)]
fn dense_trackeval_counts(
    potential: &[f64],
    gt_id_count: &[f64],
    tracker_id_count: &[f64],
) -> (u64, u64) {
    let (ng, nt) = (gt_id_count.len(), tracker_id_count.len());
    // The square (ng + nt) matrices of TrackEval, built the same way: rows = GT
    // ids then tracker dummies, columns = tracker ids then GT dummies.
    let size = ng + nt;
    let mut fn_mat = vec![0.0f64; size * size];
    let mut fp_mat = vec![0.0f64; size * size];
    for row in ng..size {
        fp_mat[row * size..row * size + nt].fill(FORBIDDEN);
    }
    for g in 0..ng {
        fn_mat[g * size + nt..(g + 1) * size].fill(FORBIDDEN);
    }
    for g in 0..ng {
        fn_mat[g * size..g * size + nt].fill(gt_id_count[g]);
        fn_mat[g * size + nt + g] = gt_id_count[g];
    }
    for k in 0..nt {
        for row in 0..ng {
            fp_mat[row * size + k] = tracker_id_count[k];
        }
        fp_mat[(k + ng) * size + k] = tracker_id_count[k];
    }
    for g in 0..ng {
        for k in 0..nt {
            fn_mat[g * size + k] -= potential[g * nt + k];
            fp_mat[g * size + k] -= potential[g * nt + k];
        }
    }
    let cost: Vec<f64> = fn_mat.iter().zip(&fp_mat).map(|(a, b)| a + b).collect();
    let assigned = linear_sum_assignment(&cost, size, size, false).unwrap();
    let idfn: f64 = assigned.iter().map(|&(r, c)| fn_mat[r * size + c]).sum();
    let idfp: f64 = assigned.iter().map(|&(r, c)| fp_mat[r * size + c]).sum();
    (idfn as u64, idfp as u64)
}

/// Combines sequences (TrackEval `Identity.combine_sequences`): counts summed,
/// ratios recomputed.
pub fn combine_sequences(all: &[IdentityResult]) -> IdentityResult {
    let (mut tp, mut fn_, mut fp) = (0, 0, 0);
    for r in all {
        tp += r.idtp;
        fn_ += r.idfn;
        fp += r.idfp;
    }
    IdentityResult::from_counts(tp, fn_, fp)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motchallenge::MotRow;

    fn eval(gt: &[MotRow], tr: &[MotRow]) -> IdentityResult {
        eval_sequence(&SequenceData::from_rows(gt, tr, None).unwrap()).unwrap()
    }

    fn track(id: i64, frames: impl IntoIterator<Item = u32>, x: f64) -> Vec<MotRow> {
        frames
            .into_iter()
            .map(|t| MotRow::new(t, id, x, 0.0, 10.0, 10.0))
            .collect()
    }

    #[test]
    fn switch_keeps_the_longer_part() {
        // GT of 10 frames: tracker id 1 for 7 frames, id 2 for 3. Best: GT<->1.
        let gt = track(1, 1..=10, 0.0);
        let tr = [track(1, 1..=7, 0.0), track(2, 8..=10, 0.0)].concat();
        let r = eval(&gt, &tr);
        assert_eq!((r.idtp, r.idfn, r.idfp), (7, 3, 3));
        assert_eq!(r.idf1, 0.7);
    }

    #[test]
    fn unmatched_ids_go_to_dummies() {
        // Two GTs of 4 frames; one tracker id of 8 frames, on GT 1 in 2 of them.
        // Pairing it with GT 1 costs (4-2)+(8-2) = 8 against 4+8 = 12 for leaving
        // both on dummies; GT 2 stays unassigned either way.
        let gt = [track(1, 1..=4, 0.0), track(2, 1..=4, 100.0)].concat();
        let tr = [track(5, 1..=2, 0.0), track(5, 3..=8, 300.0)].concat();
        let r = eval(&gt, &tr);
        assert_eq!((r.idtp, r.idfn, r.idfp), (2, 6, 6));
    }

    #[test]
    fn iou_exactly_half_matches() {
        let gt = track(1, 1..=2, 0.0);
        let tr: Vec<MotRow> = (1..=2)
            .map(|t| MotRow::new(t, 3, 0.0, 0.0, 10.0, 5.0))
            .collect();
        assert_eq!(eval(&gt, &tr).idtp, 2);
    }

    #[test]
    fn sparse_equals_dense_trackeval() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for trial in 0..300 {
            let ng = rng.random_range(1..8);
            let nt = rng.random_range(1..10);
            let gc: Vec<f64> = (0..ng).map(|_| rng.random_range(1..20) as f64).collect();
            let tc: Vec<f64> = (0..nt).map(|_| rng.random_range(1..20) as f64).collect();
            // Sparse, tie-rich potentials bounded by both counts.
            let potential: Vec<f64> = (0..ng * nt)
                .map(|i| {
                    let cap = gc[i / nt].min(tc[i % nt]);
                    if rng.random::<f64>() < 0.3 {
                        rng.random_range(0..=cap as u32) as f64
                    } else {
                        0.0
                    }
                })
                .collect();
            let sparse: Vec<Potential> = (0..ng * nt)
                .filter(|&i| potential[i] > 0.0)
                .map(|i| Potential {
                    gt: (i / nt) as u32,
                    tracker: (i % nt) as u32,
                    frames: potential[i],
                })
                .collect();
            let matched = max_weight_matching(&sparse, ng, nt).unwrap();
            let (sum_g, sum_t): (f64, f64) = (gc.iter().sum(), tc.iter().sum());
            let want = dense_trackeval_counts(&potential, &gc, &tc);
            assert_eq!(
                ((sum_g - matched) as u64, (sum_t - matched) as u64),
                want,
                "trial {trial}"
            );
        }
    }

    /// Many ids: 200,000 GT and 300,000 tracker ids (a dense id-by-id matrix would
    /// be 480 GB); memory follows the overlaps. Every GT id is tracked by its own
    /// tracker id for 2 frames, half of them with a second tracker id for a third frame.
    #[test]
    fn many_ids_are_counted_sparsely() {
        let n = 200_000u32;
        let per_frame = 1000;
        let (mut gt, mut tr) = (Vec::new(), Vec::new());
        for i in 0..n {
            let (frame, x) = (1 + 3 * (i / per_frame), 20.0 * (i % per_frame) as f64);
            for t in 0..3 {
                gt.push(MotRow::new(frame + t, i as i64, x, 0.0, 10.0, 10.0));
            }
            for t in 0..2 {
                tr.push(MotRow::new(frame + t, i as i64, x, 0.0, 10.0, 10.0));
            }
            if i % 2 == 0 {
                tr.push(MotRow::new(
                    frame + 2,
                    n as i64 + i as i64,
                    x,
                    0.0,
                    10.0,
                    10.0,
                ));
            }
        }
        let r = eval(&gt, &tr);
        let half = n as u64 / 2;
        assert_eq!((r.idtp, r.idfn, r.idfp), (2 * n as u64, n as u64, half));
    }

    #[test]
    fn empty_and_combine() {
        let gt = track(1, 1..=4, 0.0);
        assert_eq!(eval(&gt, &[]), IdentityResult::from_counts(0, 4, 0));
        assert_eq!(eval(&[], &gt), IdentityResult::from_counts(0, 0, 4));
        let c = combine_sequences(&[eval(&gt, &[]), eval(&gt, &gt)]);
        assert_eq!((c.idtp, c.idfn, c.idfp, c.idr, c.idp), (4, 4, 0, 0.5, 1.0));
    }
}

//! One sequence, laid out the way every tracking metric reads it.
//!
//! This is TrackEval's `get_preprocessed_seq_data` for MOTChallenge 2D boxes
//! without preprocessing: per frame the GT ids, the tracker ids and their IoU
//! matrix; GT rows whose `conf` truncates to 0 dropped (TrackEval does that even
//! with `DO_PREPROC=False`); ids relabelled per sequence to `0..num_ids` in
//! ascending order of the original id (`np.unique`). Within a frame, boxes keep
//! their input order, because that order is what breaks ties in the
//! assignments, exactly as in TrackEval.

use motdetr_geometry::{BoxXyxy, iou_xyxy};

use crate::error::{MetricsError, Side};
use crate::id_hash::IdMap;
use crate::motchallenge::MotRow;

/// A GT box and a tracker box of one frame that overlap: a non-zero entry of the
/// frame's IoU matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Overlap {
    /// Row: index into [`Frame::gt_ids`].
    pub gt: u32,
    /// Column: index into [`Frame::tracker_ids`].
    pub tracker: u32,
    /// IoU, in `(0, 1]`.
    pub iou: f64,
}

/// One frame: ids (relabelled) and the IoU of every GT/tracker pair.
///
/// The `[n, m]` IoU matrix is stored sparsely: boxes of a frame mostly do not
/// overlap, and every metric only ever looks at the non-zero entries (TrackEval's
/// zeros add exactly 0 to its sums and never pass a threshold).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// `[n]` GT ids in `0..num_gt_ids`, input order.
    pub gt_ids: Vec<u32>,
    /// `[m]` tracker ids in `0..num_tracker_ids`, input order.
    pub tracker_ids: Vec<u32>,
    /// The non-zero IoU entries in row-major order (by `gt`, then `tracker`).
    pub overlaps: Vec<Overlap>,
}

impl Frame {
    /// IoU of GT box `i` and tracker box `j` (0 when they do not overlap).
    pub fn iou(&self, i: usize, j: usize) -> f64 {
        self.overlaps
            .binary_search_by(|o| (o.gt as usize, o.tracker as usize).cmp(&(i, j)))
            .map_or(0.0, |k| self.overlaps[k].iou)
    }

    /// The dense `[n, m]` row-major IoU matrix, `s[i * m + j]`.
    pub fn similarity(&self) -> Vec<f64> {
        let m = self.tracker_ids.len();
        let mut s = vec![0.0; self.gt_ids.len() * m];
        for o in &self.overlaps {
            s[o.gt as usize * m + o.tracker as usize] = o.iou;
        }
        s
    }
}

/// A sequence ready for the metrics.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SequenceData {
    /// `[num_frames]`, frame `t` (0-based) holds the rows of file frame `t + 1`.
    pub frames: Vec<Frame>,
    pub num_gt_ids: usize,
    pub num_tracker_ids: usize,
    pub num_gt_dets: usize,
    pub num_tracker_dets: usize,
}

impl SequenceData {
    /// Builds the sequence from MOTChallenge rows.
    ///
    /// `num_frames`: the sequence length (`seqLength`); `None` means the last frame
    /// that holds a GT or tracker row. It only matters for `CLR_Frames` and
    /// `FP_per_frame`; a row after it is an error, as in TrackEval.
    pub fn from_rows(
        gt_rows: &[MotRow],
        tracker_rows: &[MotRow],
        num_frames: Option<usize>,
    ) -> Result<Self, MetricsError> {
        validate(gt_rows, Side::GroundTruth)?;
        validate(tracker_rows, Side::Tracker)?;
        let last_frame = gt_rows
            .iter()
            .chain(tracker_rows)
            .map(|r| r.frame as usize)
            .max()
            .unwrap_or(0);
        let num_frames = num_frames.unwrap_or(last_frame);
        // Frames are laid out densely below: the length, not the rows, sets the memory.
        if num_frames > crate::motchallenge::MAX_FRAMES {
            return Err(MetricsError::TooManyFrames { num_frames });
        }
        for (side, rows) in [(Side::GroundTruth, gt_rows), (Side::Tracker, tracker_rows)] {
            if let Some((index, r)) = rows
                .iter()
                .enumerate()
                .find(|(_, r)| r.frame as usize > num_frames)
            {
                return Err(MetricsError::FrameOutOfRange {
                    side,
                    index,
                    frame: r.frame,
                    id: r.id,
                    num_frames,
                });
            }
        }

        // Duplicates are checked on the raw GT, before zero-marked rows go: TrackEval
        // runs `_check_unique_ids` before its GT filter.
        // `conf` is cast with `astype(int)` there, so 0.5 counts as 0 as well.
        let gt_kept: Vec<MotRow> = gt_rows
            .iter()
            .filter(|r| r.conf.trunc() != 0.0)
            .copied()
            .collect();
        if gt_kept.len() != gt_rows.len() {
            Relabelled::new(gt_rows, num_frames, Side::GroundTruth)?;
        }
        let gt = Relabelled::new(&gt_kept, num_frames, Side::GroundTruth)?;
        let tr = Relabelled::new(tracker_rows, num_frames, Side::Tracker)?;

        let mut frames = Vec::with_capacity(num_frames);
        let (mut by_x0, mut row_hits) = (Vec::new(), Vec::new());
        for t in 0..num_frames {
            let (g0, g1) = (gt.frame_start[t], gt.frame_start[t + 1]);
            let (k0, k1) = (tr.frame_start[t], tr.frame_start[t + 1]);
            let gt_boxes = &gt.boxes[g0..g1];
            let tr_boxes = &tr.boxes[k0..k1];
            let mut overlaps = Vec::new();
            overlap_candidates(gt_boxes, tr_boxes, &mut by_x0, &mut row_hits, |i, j| {
                // `iou_xyxy` on corners computed once per box is `iou_xywh`'s exact
                // arithmetic (it converts with the same `x + w` first).
                let iou = iou_xyxy(gt_boxes[i], tr_boxes[j]);
                if iou != 0.0 {
                    overlaps.push(Overlap {
                        gt: i as u32,
                        tracker: j as u32,
                        iou,
                    });
                }
            });
            frames.push(Frame {
                gt_ids: gt.ids[g0..g1].to_vec(),
                tracker_ids: tr.ids[k0..k1].to_vec(),
                overlaps,
            });
        }
        Ok(Self {
            frames,
            num_gt_ids: gt.num_ids,
            num_tracker_ids: tr.num_ids,
            num_gt_dets: gt.ids.len(),
            num_tracker_dets: tr.ids.len(),
        })
    }

    pub fn num_frames(&self) -> usize {
        self.frames.len()
    }
}

/// Calls `visit(i, j)`, row by row and in ascending `j` within a row, for every
/// GT box `i` and tracker box `j` that overlap in x; all other pairs have IoU
/// exactly 0 (`iou_xyxy` returns +0.0 for them), so skipping them changes nothing.
///
/// A sweep over the tracker boxes sorted by left edge: for a GT box, candidates
/// start within the widest tracker box (plus a rounding margin) left of its left
/// edge and end at its right edge.
fn overlap_candidates(
    gt: &[BoxXyxy],
    tracker: &[BoxXyxy],
    by_x0: &mut Vec<usize>,
    row_hits: &mut Vec<usize>,
    mut visit: impl FnMut(usize, usize),
) {
    if gt.is_empty() || tracker.is_empty() {
        return;
    }
    by_x0.clear();
    by_x0.extend(0..tracker.len());
    by_x0.sort_unstable_by(|&a, &b| tracker[a].x0.total_cmp(&tracker[b].x0));
    let widest = tracker.iter().map(|b| b.x1 - b.x0).fold(0.0, f64::max);
    for (i, g) in gt.iter().enumerate() {
        let margin = 1.0 + 1e-9 * (g.x0.abs() + widest);
        let lo = by_x0.partition_point(|&k| tracker[k].x0 < g.x0 - widest - margin);
        let hi = by_x0.partition_point(|&k| tracker[k].x0 < g.x1);
        row_hits.clear();
        for &k in &by_x0[lo..hi] {
            // Same test as the intersection width `min(x1) - max(x0) > 0`.
            if g.x1.min(tracker[k].x1) - g.x0.max(tracker[k].x0) > 0.0 {
                row_hits.push(k);
            }
        }
        // Few hits per row: an insertion sort beats the general sort's set-up.
        for k in 1..row_hits.len() {
            let mut q = k;
            while q > 0 && row_hits[q - 1] > row_hits[q] {
                row_hits.swap(q - 1, q);
                q -= 1;
            }
        }
        for &j in row_hits.iter() {
            visit(i, j);
        }
    }
}

fn validate(rows: &[MotRow], side: Side) -> Result<(), MetricsError> {
    for (index, r) in rows.iter().enumerate() {
        let b = r.bbox;
        let message = if r.frame == 0 {
            "frame must be >= 1 (frames are 1-based)".to_string()
        } else if !(b.x.is_finite() && b.y.is_finite() && b.w.is_finite() && b.h.is_finite()) {
            format!("box must be finite, found {b:?}")
        } else if !(b.w > 0.0 && b.h > 0.0) {
            format!("width and height must be > 0, found {} x {}", b.w, b.h)
        } else if let Some(message) = crate::motchallenge::box_overflow(b) {
            message
        } else if !r.conf.is_finite() {
            format!("conf must be finite, found {}", r.conf)
        } else {
            continue;
        };
        return Err(MetricsError::InvalidRow {
            side,
            index,
            frame: r.frame,
            id: r.id,
            message,
        });
    }
    Ok(())
}

/// Rows grouped by frame (stable, so input order within a frame survives) with
/// ids relabelled to `0..num_ids`.
struct Relabelled {
    /// `[num_frames + 1]` offsets into `ids` / `boxes`.
    frame_start: Vec<usize>,
    ids: Vec<u32>,
    boxes: Vec<BoxXyxy>,
    num_ids: usize,
}

impl Relabelled {
    fn new(rows: &[MotRow], num_frames: usize, side: Side) -> Result<Self, MetricsError> {
        // Ids in first-seen order, then ranked: label = rank of the id among the
        // distinct ids, as `np.unique` numbers them. Ids usually span a small
        // range: index a table by `id - min` then; hash them otherwise.
        let (min_id, max_id) = rows.iter().fold((i64::MAX, i64::MIN), |(lo, hi), r| {
            (lo.min(r.id), hi.max(r.id))
        });
        let span = (max_id as i128 - min_id as i128 + 1).max(0) as u128;
        let mut provisional = Vec::with_capacity(rows.len());
        let mut unique: Vec<i64> = Vec::new();
        if span <= (4 * rows.len() as u128).max(1 << 16) {
            let mut seen = vec![u32::MAX; span as usize];
            for r in rows {
                let s = &mut seen[(r.id - min_id) as usize];
                if *s == u32::MAX {
                    *s = unique.len() as u32;
                    unique.push(r.id);
                }
                provisional.push(*s);
            }
        } else {
            let mut first_seen: IdMap<i64, u32> = IdMap::default();
            for r in rows {
                let next = unique.len() as u32;
                let p = *first_seen.entry(r.id).or_insert(next);
                if p == next {
                    unique.push(r.id);
                }
                provisional.push(p);
            }
        }
        let mut order: Vec<u32> = (0..unique.len() as u32).collect();
        order.sort_unstable_by_key(|&p| unique[p as usize]);
        let mut rank = vec![0u32; unique.len()];
        for (label, &p) in order.iter().enumerate() {
            rank[p as usize] = label as u32;
        }

        // Counting sort by frame: stable and O(rows).
        let mut frame_start = vec![0usize; num_frames + 2];
        for r in rows {
            frame_start[r.frame as usize] += 1;
        }
        for t in 1..frame_start.len() {
            frame_start[t] += frame_start[t - 1];
        }
        // frame_start[f] is now the end of file frame f = start of 0-based frame f.
        let mut cursor = frame_start.clone();
        let mut ids = vec![0u32; rows.len()];
        let mut boxes = vec![BoxXyxy::default(); rows.len()];
        for (r, &p) in rows.iter().zip(&provisional) {
            let slot = &mut cursor[r.frame as usize - 1];
            ids[*slot] = rank[p as usize];
            boxes[*slot] = r.bbox.to_xyxy();
            *slot += 1;
        }
        // Duplicates are looked for on the frame-sorted ids, so that rows in any order
        // are checked (in input order, `(f2, 1), (f1, 1), (f2, 1)` would hide the second
        // `(f2, 1)` from a "same frame as the last time" test): frames come in ascending
        // order here, so `last_frame[id] == frame` finds a repeat in O(1) per row.
        let mut last_frame = vec![0u32; unique.len()];
        for t in 0..num_frames {
            let frame = t as u32 + 1;
            for &label in &ids[frame_start[t]..frame_start[t + 1]] {
                let seen = &mut last_frame[label as usize];
                if *seen == frame {
                    return Err(MetricsError::DuplicateId {
                        side,
                        frame,
                        id: unique[order[label as usize] as usize],
                    });
                }
                *seen = frame;
            }
        }
        frame_start.truncate(num_frames + 1);
        Ok(Self {
            frame_start,
            ids,
            boxes,
            num_ids: unique.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relabels_keeps_order_and_drops_zero_marked_gt() {
        let gt = vec![
            MotRow::new(2, 900, 0.0, 0.0, 10.0, 10.0),
            MotRow::new(1, 50, 0.0, 0.0, 10.0, 10.0),
            MotRow {
                conf: 0.0,
                ..MotRow::new(1, 7, 0.0, 0.0, 10.0, 10.0)
            },
            MotRow::new(2, 50, 20.0, 0.0, 10.0, 10.0),
        ];
        let tr = vec![MotRow::new(2, -4, 0.0, 0.0, 10.0, 5.0)];
        let s = SequenceData::from_rows(&gt, &tr, Some(3)).unwrap();
        assert_eq!(s.num_frames(), 3);
        assert_eq!((s.num_gt_ids, s.num_gt_dets), (2, 3));
        assert_eq!((s.num_tracker_ids, s.num_tracker_dets), (1, 1));
        assert_eq!(s.frames[0].gt_ids, vec![0]);
        assert_eq!(s.frames[1].gt_ids, vec![1, 0]);
        assert_eq!(s.frames[1].tracker_ids, vec![0]);
        assert_eq!(s.frames[1].similarity(), vec![0.5, 0.0]);
        assert_eq!(
            s.frames[1].overlaps,
            vec![Overlap {
                gt: 0,
                tracker: 0,
                iou: 0.5
            }]
        );
        assert_eq!((s.frames[1].iou(0, 0), s.frames[1].iou(1, 0)), (0.5, 0.0));
        assert!(s.frames[2].gt_ids.is_empty() && s.frames[2].similarity().is_empty());
    }

    #[test]
    fn sweep_finds_every_overlap() {
        use motdetr_geometry::{BoxXywh, iou_xywh};
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..300 {
            let boxes = |rng: &mut rand_chacha::ChaCha8Rng, n: usize| -> Vec<BoxXywh> {
                (0..n)
                    .map(|_| {
                        BoxXywh::new(
                            rng.random_range(0.0..200.0),
                            rng.random_range(0.0..50.0),
                            rng.random_range(0.5..60.0),
                            rng.random_range(0.5..60.0),
                        )
                    })
                    .collect()
            };
            let (na, nb) = (rng.random_range(0..15), rng.random_range(0..15));
            let (a, b) = (boxes(&mut rng, na), boxes(&mut rng, nb));
            let (ax, bx): (Vec<BoxXyxy>, Vec<BoxXyxy>) = (
                a.iter().map(|x| x.to_xyxy()).collect(),
                b.iter().map(|x| x.to_xyxy()).collect(),
            );
            let mut got = vec![0.0; na * nb];
            let mut order = Vec::new();
            overlap_candidates(&ax, &bx, &mut Vec::new(), &mut Vec::new(), |i, j| {
                order.push((i, j));
                got[i * nb + j] = iou_xyxy(ax[i], bx[j]);
            });
            assert!(order.windows(2).all(|w| w[0] < w[1]), "row-major order");
            for i in 0..na {
                for j in 0..nb {
                    assert_eq!(got[i * nb + j].to_bits(), iou_xywh(a[i], b[j]).to_bits());
                }
            }
        }
    }

    #[test]
    fn huge_id_ranges_relabel_like_small_ones() {
        let ids = [i64::MIN, -5, 0, 7, i64::MAX];
        let gt: Vec<MotRow> = ids
            .iter()
            .map(|&id| MotRow::new(1, id, 0.0, 0.0, 1.0, 1.0))
            .collect();
        let s = SequenceData::from_rows(&gt, &[], None).unwrap();
        assert_eq!(s.frames[0].gt_ids, vec![0, 1, 2, 3, 4]);
        let rev: Vec<MotRow> = gt.iter().rev().copied().collect();
        let s = SequenceData::from_rows(&rev, &[], None).unwrap();
        assert_eq!(s.frames[0].gt_ids, vec![4, 3, 2, 1, 0]);
    }

    #[test]
    fn refuses_bad_rows() {
        let ok = MotRow::new(1, 1, 0.0, 0.0, 1.0, 1.0);
        let cases = [
            (vec![MotRow { frame: 0, ..ok }], "frame must be >= 1"),
            (vec![MotRow::new(1, 1, f64::NAN, 0.0, 1.0, 1.0)], "finite"),
            (vec![MotRow::new(1, 1, 0.0, 0.0, 0.0, 1.0)], "> 0"),
            (vec![MotRow::new(1, 1, 0.0, 0.0, 1e200, 1e200)], "too large"),
            (
                vec![MotRow::new(1, 1, 1e308, 0.0, 1.7e308, 1.0)],
                "too large",
            ),
            (vec![ok, ok], "twice in frame 1"),
            (vec![MotRow { frame: 9, ..ok }], "only 5 frames"),
        ];
        for (rows, what) in cases {
            let e = SequenceData::from_rows(&[], &rows, Some(5))
                .unwrap_err()
                .to_string();
            assert!(e.contains(what) && e.contains("tracker"), "{e}");
        }
        // Rows built in code in any order: a duplicate after a row of an earlier frame
        // is found too, and named by its original id.
        let rows = [
            MotRow::new(2, 17, 0.0, 0.0, 1.0, 1.0),
            MotRow::new(1, 17, 0.0, 0.0, 1.0, 1.0),
            MotRow::new(2, 5, 0.0, 0.0, 1.0, 1.0),
            MotRow::new(2, 17, 5.0, 5.0, 1.0, 1.0),
        ];
        for (gt, tr) in [(&rows[..], &[][..]), (&[][..], &rows[..])] {
            let e = SequenceData::from_rows(gt, tr, None).unwrap_err();
            assert!(
                matches!(
                    e,
                    MetricsError::DuplicateId {
                        frame: 2,
                        id: 17,
                        ..
                    }
                ),
                "{e}"
            );
            assert!(
                e.to_string().contains("id 17 appears twice in frame 2"),
                "{e}"
            );
        }
        // Duplicates in GT count even when one of them is zero-marked.
        let gt = vec![ok, MotRow { conf: 0.0, ..ok }];
        let e = SequenceData::from_rows(&gt, &[], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ground-truth"), "{e}");
    }

    /// Rows built in code with a wild frame number, or a wild sequence length, are refused
    /// before the frame-by-frame layout is allocated (it would be gigabytes).
    #[test]
    fn refuses_sequences_longer_than_the_limit() {
        use crate::motchallenge::MAX_FRAMES;
        let far = MotRow::new(1_000_000_000, 1, 0.0, 0.0, 1.0, 1.0);
        let e = SequenceData::from_rows(&[far], &[], None).unwrap_err();
        assert!(matches!(e, MetricsError::TooManyFrames { .. }), "{e}");
        let e = SequenceData::from_rows(&[], &[], Some(MAX_FRAMES + 1)).unwrap_err();
        assert!(e.to_string().contains("1000001 frames"), "{e}");
        let s = SequenceData::from_rows(&[], &[], Some(MAX_FRAMES)).unwrap();
        assert_eq!(s.num_frames(), MAX_FRAMES);
    }
}

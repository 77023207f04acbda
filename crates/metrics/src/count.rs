//! Counts of boxes and ids (TrackEval's `metrics/count.py`).

use crate::sequence::SequenceData;

/// `Dets`, `GT_Dets`, `IDs`, `GT_IDs` of one sequence, or their sums.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CountResult {
    /// Tracker boxes.
    pub dets: u64,
    /// GT boxes (after dropping zero-marked rows).
    pub gt_dets: u64,
    /// Distinct tracker ids.
    pub ids: u64,
    /// Distinct GT ids.
    pub gt_ids: u64,
}

/// Counts of one sequence.
pub fn eval_sequence(data: &SequenceData) -> CountResult {
    CountResult {
        dets: data.num_tracker_dets as u64,
        gt_dets: data.num_gt_dets as u64,
        ids: data.num_tracker_ids as u64,
        gt_ids: data.num_gt_ids as u64,
    }
}

/// Sums over sequences (ids are per sequence, so `IDs` adds up across them).
pub fn combine_sequences(all: &[CountResult]) -> CountResult {
    all.iter().fold(CountResult::default(), |a, r| CountResult {
        dets: a.dets + r.dets,
        gt_dets: a.gt_dets + r.gt_dets,
        ids: a.ids + r.ids,
        gt_ids: a.gt_ids + r.gt_ids,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motchallenge::MotRow;

    #[test]
    fn counts_and_sums() {
        let gt = [
            MotRow::new(1, 4, 0.0, 0.0, 1.0, 1.0),
            MotRow::new(2, 4, 0.0, 0.0, 1.0, 1.0),
        ];
        let tr = [
            MotRow::new(1, 1, 0.0, 0.0, 1.0, 1.0),
            MotRow::new(1, 2, 0.0, 0.0, 1.0, 1.0),
        ];
        let c = eval_sequence(&SequenceData::from_rows(&gt, &tr, None).unwrap());
        assert_eq!(
            c,
            CountResult {
                dets: 2,
                gt_dets: 2,
                ids: 2,
                gt_ids: 1
            }
        );
        assert_eq!(combine_sequences(&[c, c]).ids, 4);
    }
}

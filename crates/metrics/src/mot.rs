//! The tracking-metrics facade: every TrackEval metric of a sequence in one call.
//!
//! ```
//! use motdetr_metrics::motchallenge::MotRow;
//! use motdetr_metrics::mot;
//!
//! let gt: Vec<MotRow> = (1..=3).map(|t| MotRow::new(t, 1, 10.0 * t as f64, 0.0, 20.0, 40.0)).collect();
//! let tracker: Vec<MotRow> = gt.iter().map(|r| MotRow { id: 42, ..*r }).collect();
//! let result = mot::evaluate_sequence(&gt, &tracker, None)?;
//! let m = result.metrics();
//! assert_eq!(m["HOTA"], 1.0);
//! assert_eq!(m["IDSW"], 0.0);
//! // Several sequences: combine their results (not the mean of their HOTA).
//! let all = mot::combine(&[result.clone(), result]);
//! assert_eq!(all.metrics()["CLR_TP"], 6.0);
//! # Ok::<(), motdetr_metrics::MetricsError>(())
//! ```

use std::collections::BTreeMap;

use serde_json::{Map, Value};

use crate::clear::{self, ClearResult};
use crate::count::{self, CountResult};
use crate::error::MetricsError;
use crate::hota::{self, ALPHAS, HotaResult};
use crate::identity::{self, IdentityResult};
use crate::motchallenge::MotRow;
use crate::sequence::SequenceData;

/// All tracking metrics of one sequence (TrackEval's raw `eval_sequence`
/// values) or of several combined (TrackEval's `COMBINED_SEQ`).
#[derive(Debug, Clone, PartialEq)]
pub struct MotResult {
    pub hota: HotaResult,
    pub clear: ClearResult,
    pub identity: IdentityResult,
    pub count: CountResult,
}

/// Names in [`MotResult::metrics`] whose values are counts (integers).
pub const INTEGER_METRICS: &[&str] = &[
    "CLR_TP",
    "CLR_FN",
    "CLR_FP",
    "IDSW",
    "MT",
    "PT",
    "ML",
    "Frag",
    "CLR_Frames",
    "TP",
    "FP",
    "FN",
    "IDTP",
    "IDFN",
    "IDFP",
    "Dets",
    "GT_Dets",
    "IDs",
    "GT_IDs",
];

/// Names in [`MotResult::per_alpha`] whose values are counts (integers).
pub const INTEGER_PER_ALPHA: &[&str] = &["HOTA_TP", "HOTA_FN", "HOTA_FP"];

/// Evaluates one sequence given as MOTChallenge rows.
///
/// `num_frames` is the sequence length (`seqLength`); `None` takes the last
/// frame holding a row. Ground-truth rows whose `conf` truncates to 0 are
/// ignored, as TrackEval ignores them. Errors on invalid rows (non-finite or
/// non-positive boxes, frame 0 or past `num_frames`, an id twice in a frame).
pub fn evaluate_sequence(
    gt_rows: &[MotRow],
    tracker_rows: &[MotRow],
    num_frames: Option<usize>,
) -> Result<MotResult, MetricsError> {
    evaluate_data(&SequenceData::from_rows(gt_rows, tracker_rows, num_frames)?)
}

/// Evaluates one prepared sequence.
pub fn evaluate_data(data: &SequenceData) -> Result<MotResult, MetricsError> {
    Ok(MotResult {
        hota: hota::eval_sequence(data)?,
        clear: clear::eval_sequence(data)?,
        identity: identity::eval_sequence(data)?,
        count: count::eval_sequence(data),
    })
}

/// Combines sequences the way TrackEval's `combine_sequences` does, metric by metric.
pub fn combine(results: &[MotResult]) -> MotResult {
    let hotas: Vec<HotaResult> = results.iter().map(|r| r.hota.clone()).collect();
    let clears: Vec<ClearResult> = results.iter().map(|r| r.clear.clone()).collect();
    let ids: Vec<IdentityResult> = results.iter().map(|r| r.identity.clone()).collect();
    let counts: Vec<CountResult> = results.iter().map(|r| r.count).collect();
    MotResult {
        hota: hota::combine_sequences(&hotas),
        clear: clear::combine_sequences(&clears),
        identity: identity::combine_sequences(&ids),
        count: count::combine_sequences(&counts),
    }
}

impl MotResult {
    /// Every scalar under TrackEval's name: the HOTA family as the mean over the
    /// 19 alphas (plus `HOTA(0)`, `LocA(0)`, `HOTALocA(0)` at alpha 0.05), CLEAR,
    /// Identity and counts. Fractions, not percentages. Counts are exact in `f64`.
    pub fn metrics(&self) -> BTreeMap<String, f64> {
        let h = &self.hota;
        let c = &self.clear;
        let i = &self.identity;
        let n = &self.count;
        let mean = HotaResult::mean;
        let entries: [(&str, f64); 47] = [
            ("HOTA", mean(&h.hota)),
            ("DetA", mean(&h.det_a)),
            ("AssA", mean(&h.ass_a)),
            ("DetRe", mean(&h.det_re)),
            ("DetPr", mean(&h.det_pr)),
            ("AssRe", mean(&h.ass_re)),
            ("AssPr", mean(&h.ass_pr)),
            ("LocA", mean(&h.loc_a)),
            ("OWTA", mean(&h.owta)),
            ("HOTA(0)", h.hota_0()),
            ("LocA(0)", h.loc_a_0()),
            ("HOTALocA(0)", h.hota_loc_a_0()),
            ("MOTA", c.mota),
            ("MOTP", c.motp),
            ("MODA", c.moda),
            ("sMOTA", c.smota),
            ("CLR_Re", c.clr_re),
            ("CLR_Pr", c.clr_pr),
            ("CLR_F1", c.clr_f1),
            ("MOTAL", c.motal),
            ("MOTP_sum", c.motp_sum),
            ("FP_per_frame", c.fp_per_frame),
            ("MTR", c.mtr),
            ("PTR", c.ptr),
            ("MLR", c.mlr),
            ("CLR_TP", c.tp as f64),
            ("CLR_FN", c.fn_ as f64),
            ("CLR_FP", c.fp as f64),
            ("IDSW", c.idsw as f64),
            ("MT", c.mt as f64),
            ("PT", c.pt as f64),
            ("ML", c.ml as f64),
            ("Frag", c.frag as f64),
            ("CLR_Frames", c.frames as f64),
            ("TP", c.tp as f64),
            ("FP", c.fp as f64),
            ("FN", c.fn_ as f64),
            ("IDF1", i.idf1),
            ("IDR", i.idr),
            ("IDP", i.idp),
            ("IDTP", i.idtp as f64),
            ("IDFN", i.idfn as f64),
            ("IDFP", i.idfp as f64),
            ("Dets", n.dets as f64),
            ("GT_Dets", n.gt_dets as f64),
            ("IDs", n.ids as f64),
            ("GT_IDs", n.gt_ids as f64),
        ];
        entries
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect()
    }

    /// The per-alpha HOTA arrays (19 values each) and `alpha` itself.
    pub fn per_alpha(&self) -> BTreeMap<String, Vec<f64>> {
        let h = &self.hota;
        let counts = |v: &[u64; hota::NUM_ALPHAS]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
        let mut m = BTreeMap::new();
        m.insert("alpha".to_string(), ALPHAS.to_vec());
        for (name, values) in [
            ("HOTA", &h.hota),
            ("DetA", &h.det_a),
            ("AssA", &h.ass_a),
            ("DetRe", &h.det_re),
            ("DetPr", &h.det_pr),
            ("AssRe", &h.ass_re),
            ("AssPr", &h.ass_pr),
            ("LocA", &h.loc_a),
            ("OWTA", &h.owta),
        ] {
            m.insert(name.to_string(), values.to_vec());
        }
        m.insert("HOTA_TP".to_string(), counts(&h.tp));
        m.insert("HOTA_FN".to_string(), counts(&h.fn_));
        m.insert("HOTA_FP".to_string(), counts(&h.fp));
        m
    }

    /// `{"metrics": {...}, "per_alpha": {...}}` as in the oracle's `expected.json`,
    /// counts written as JSON integers.
    pub fn to_json(&self) -> Value {
        let metrics: Map<String, Value> = self
            .metrics()
            .into_iter()
            .map(|(k, v)| {
                let is_int = INTEGER_METRICS.contains(&k.as_str());
                (k, number(v, is_int))
            })
            .collect();
        let per_alpha: Map<String, Value> = self
            .per_alpha()
            .into_iter()
            .map(|(k, v)| {
                let is_int = INTEGER_PER_ALPHA.contains(&k.as_str());
                (
                    k,
                    Value::Array(v.into_iter().map(|x| number(x, is_int)).collect()),
                )
            })
            .collect();
        serde_json::json!({ "metrics": metrics, "per_alpha": per_alpha })
    }
}

fn number(v: f64, is_int: bool) -> Value {
    if is_int {
        Value::from(v as u64)
    } else {
        // Every value here is finite (all divisions are guarded as in TrackEval).
        serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_complete_and_integers_are_integers() {
        let gt = [MotRow::new(1, 1, 0.0, 0.0, 10.0, 10.0)];
        let r = evaluate_sequence(&gt, &gt, Some(4)).unwrap();
        let m = r.metrics();
        assert_eq!(m.len(), 47);
        for k in INTEGER_METRICS {
            assert_eq!(m[*k].fract(), 0.0, "{k}");
        }
        assert_eq!(m["CLR_Frames"], 4.0);
        assert_eq!(m["FP_per_frame"], 0.0);
        let pa = r.per_alpha();
        assert_eq!(pa.len(), 13);
        assert!(pa.values().all(|v| v.len() == 19));
        let j = r.to_json();
        assert!(j["metrics"]["IDTP"].is_u64());
        assert!(j["metrics"]["HOTA"].is_f64());
        assert!(j["per_alpha"]["HOTA_TP"][0].is_u64());
    }
}

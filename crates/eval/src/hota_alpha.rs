//! `hota_alpha.json`: HOTA as a function of the localisation threshold alpha, per method
//! and experiment (mean over the repetitions of each repetition's combined HOTA at that
//! alpha), the data of TrackEval's HOTA-vs-alpha plot. A flat curve that drops only at
//! high alpha means the errors are association, not box precision.
//!
//! ```json
//! {"alpha": [0.05, ..., 0.95],
//!  "experiments": {"real-sort": {"MOT-DETR-3D (tiny-3d)": [0.98, ...], ...}}}
//! ```

use crate::Method;
use crate::columns::ExperimentResults;
use motdetr_metrics::hota::ALPHAS;
use serde_json::{Map, Value, json};

/// One curve per method, in table order: `(row name, alphas, mean HOTA per alpha)`, what a
/// HOTA-vs-alpha plot draws (19 alphas, HOTA as a fraction).
pub fn curves(
    results: &ExperimentResults,
    methods: &[Method],
) -> Vec<(String, Vec<f64>, Vec<f64>)> {
    let n = results.reps.len().max(1) as f64;
    methods
        .iter()
        .enumerate()
        .map(|(m, method)| {
            let mut mean = vec![0.0; ALPHAS.len()];
            for r in &results.reps {
                for (acc, v) in mean.iter_mut().zip(&r.methods[m].hota_per_alpha) {
                    *acc += v / n;
                }
            }
            (method.name.clone(), ALPHAS.to_vec(), mean)
        })
        .collect()
}

/// The JSON document (see the module docs).
pub fn to_json(results: &[ExperimentResults], methods: &[Method]) -> Value {
    let experiments: Map<String, Value> = results
        .iter()
        .map(|r| {
            let per_method: Map<String, Value> = curves(r, methods)
                .into_iter()
                .map(|(name, _, hota)| (name, json!(hota)))
                .collect();
            (r.experiment.to_string(), Value::Object(per_method))
        })
        .collect();
    json!({ "alpha": ALPHAS.to_vec(), "experiments": experiments })
}

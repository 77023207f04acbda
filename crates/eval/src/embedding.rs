//! How well a detector's re-ID embeddings separate the tomatoes of one plant, measured the
//! way MOT-DETR's tracker uses them (cosine distance against a gate). Detections are matched
//! to the ground truth of their view (greedily by score, IoU >= `min_iou`); every pair of
//! matched detections of one identity namespace (plant / sequence) is then "same identity"
//! or "different identity", and [`check`] gives, per gate, the share of each kind the gate
//! admits. A good gate admits nearly all same pairs and few different ones; the paper's 0.8
//! assumes embeddings that are trained to the end.
//!
//! Pairs are only formed within a namespace because the tracker only ever compares
//! tomatoes of one plant; the raw embeddings are L2-normalised first, as the tracker does.
//!
//! Pair shares do not say how often the tracker's nearest track is the right one: with 30
//! tomatoes on a plant, 10 % of different pairs inside the gate is three wrong candidates
//! per detection. So the check also reports the *nearest identity* rate: each matched
//! detection against every identity of its plant, each identity summarised by the mean of
//! its matched detections (the detection itself left out of its own identity's mean: an
//! ideal track that has seen every other view), right when its own identity is strictly
//! nearest. It is given for the appearance embedding (cosine distance, what MOT-DETR
//! associates by) and for the 3D position (Euclidean, what the position tracker uses), so
//! one can see whether the re-ID embedding or the geometry is the weaker cue.

use std::collections::BTreeMap;

use crate::oracle::is_scored_tomato;
use crate::{EvalError, ViewDetections};
use motdetr_data::Dataset;
use motdetr_geometry::{BoxXywh, iou_xywh};
use serde::Serialize;

/// What [`check`] measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EmbeddingCheck {
    /// Detections matched to a ground-truth box.
    pub matched: usize,
    /// All detections in the views of the dataset.
    pub detections: usize,
    pub same_pairs: usize,
    pub different_pairs: usize,
    /// Cosine-distance quartiles (25, 50, 75 %) of same- and different-identity pairs.
    pub same_quartiles: [f64; 3],
    pub different_quartiles: [f64; 3],
    /// Per gate: (gate, share of same pairs admitted, share of different pairs admitted).
    pub gates: Vec<(f64, f64, f64)>,
    /// Nearest identity by appearance and by 3D position (module docs).
    pub nearest: NearestIdentity,
}

/// The nearest-identity rates of [`check`] (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct NearestIdentity {
    /// Matched detections whose identity has another matched detection in a plant with at
    /// least two identities: the ones that can be ranked.
    pub queries: usize,
    /// Mean number of identities each query was ranked against (chance is one over it).
    pub mean_candidates: f64,
    /// Share of queries whose own identity's mean embedding is strictly nearest (cosine).
    pub appearance_top1: f64,
    /// Queries with a 3D position whose identity has another positioned detection.
    pub position_queries: usize,
    /// Share of those whose own identity's mean position is strictly nearest (Euclidean).
    pub position_top1: f64,
}

/// One matched detection: ground-truth identity, unit embedding, 3D position if any.
type Matched = (i64, Vec<f64>, Option<[f64; 3]>);

/// Counts of one plant, summed over plants before the shares are taken.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct NearestCounts {
    queries: usize,
    candidates: usize,
    appearance_right: usize,
    position_queries: usize,
    position_right: usize,
}

/// Ranks every matched detection of one plant against the plant's identities (module docs).
fn nearest_counts(items: &[Matched]) -> NearestCounts {
    // identity -> (sum of unit embeddings, count, sum of positions, positioned count)
    let mut ids: BTreeMap<i64, (Vec<f64>, usize, [f64; 3], usize)> = BTreeMap::new();
    for (id, e, p) in items {
        let entry = ids
            .entry(*id)
            .or_insert_with(|| (vec![0.0; e.len()], 0, [0.0; 3], 0));
        entry.0.iter_mut().zip(e).for_each(|(s, v)| *s += v);
        entry.1 += 1;
        if let Some(p) = p {
            (0..3).for_each(|k| entry.2[k] += p[k]);
            entry.3 += 1;
        }
    }
    let mut c = NearestCounts::default();
    if ids.len() < 2 {
        return c;
    }
    // Cosine distance to a (not necessarily unit) summed embedding; a zero sum is at 1.
    let cosine = |e: &[f64], sum: &[f64]| {
        let norm = sum.iter().map(|v| v * v).sum::<f64>().sqrt();
        1.0 - e.iter().zip(sum).map(|(a, b)| a * b).sum::<f64>() / norm.max(1e-12)
    };
    let distance = |a: [f64; 3], b: [f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>();
    for (id, e, p) in items {
        let own = &ids[id];
        if own.1 < 2 {
            continue;
        }
        c.queries += 1;
        c.candidates += ids.len();
        let own_sum: Vec<f64> = own.0.iter().zip(e).map(|(s, v)| s - v).collect();
        let d_own = cosine(e, &own_sum);
        if ids
            .iter()
            .filter(|(other, _)| *other != id)
            .all(|(_, o)| d_own < cosine(e, &o.0))
        {
            c.appearance_right += 1;
        }
        let Some(p) = p else { continue };
        if own.3 < 2 {
            continue;
        }
        let mean = |sum: [f64; 3], n: usize| sum.map(|v| v / n as f64);
        let own_mean = mean([0, 1, 2].map(|k| own.2[k] - p[k]), own.3 - 1);
        let others: Vec<[f64; 3]> = ids
            .iter()
            .filter(|(other, o)| *other != id && o.3 > 0)
            .map(|(_, o)| mean(o.2, o.3))
            .collect();
        if others.is_empty() {
            continue;
        }
        c.position_queries += 1;
        let d_own = distance(*p, own_mean);
        if others.iter().all(|&q| d_own < distance(*p, q)) {
            c.position_right += 1;
        }
    }
    c
}

/// Matches `set` to the ground truth of `dataset` and measures the pairs (module docs).
///
/// `gates` (cosine distances) must be finite and > 0, `min_iou` in (0, 1]; errors name the
/// argument, a view the dataset lacks, or too few matches.
pub fn check(
    set: &ViewDetections,
    dataset: &Dataset,
    gates: &[f64],
    min_iou: f64,
) -> Result<EmbeddingCheck, EvalError> {
    if let Some(g) = gates.iter().find(|g| !(g.is_finite() && **g > 0.0)) {
        return Err(EvalError::option(
            "gates",
            format!("{g} must be finite and > 0"),
        ));
    }
    if !(min_iou > 0.0 && min_iou <= 1.0) {
        return Err(EvalError::option(
            "min_iou",
            format!("{min_iou} must be in (0, 1]"),
        ));
    }
    // namespace -> (identity, unit embedding, position) of every matched detection
    let mut by_namespace: BTreeMap<String, Vec<Matched>> = BTreeMap::new();
    let (mut matched, mut total) = (0, 0);
    for (view, dets) in &set.views {
        let Some(i) = dataset.index_of(view) else {
            return Err(set.error(format!(
                "view `{view}` is not in {}",
                dataset.dir().display()
            )));
        };
        let truth: Vec<_> = dataset
            .annotations(i)
            .filter(|a| is_scored_tomato(a))
            .collect();
        let mut order: Vec<usize> = (0..dets.len()).collect();
        // Highest score first; ties keep file order (stable sort), so the result is fixed.
        order.sort_by(|&a, &b| dets[b].score.total_cmp(&dets[a].score));
        let mut taken = vec![false; truth.len()];
        total += dets.len();
        for k in order {
            let d = &dets[k];
            let b: BoxXywh = d.bbox_xywh();
            let best = truth
                .iter()
                .enumerate()
                .filter(|(t, _)| !taken[*t])
                .map(|(t, a)| (t, iou_xywh(b, a.bbox_xywh())))
                .filter(|&(_, iou)| iou >= min_iou)
                .max_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((t, _)) = best {
                taken[t] = true;
                matched += 1;
                let norm = d
                    .embedding
                    .iter()
                    .map(|&v| f64::from(v).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let unit = d
                    .embedding
                    .iter()
                    .map(|&v| f64::from(v) / norm.max(1e-12))
                    .collect();
                by_namespace
                    .entry(truth[t].seq.to_string())
                    .or_default()
                    .push((truth[t].track_id, unit, d.position));
            }
        }
    }
    let (mut same, mut different) = (Vec::new(), Vec::new());
    for items in by_namespace.values() {
        for (a, (id_a, ea, _)) in items.iter().enumerate() {
            for (id_b, eb, _) in &items[a + 1..] {
                let cos: f64 = ea.iter().zip(eb).map(|(x, y)| x * y).sum();
                if id_a == id_b {
                    same.push(1.0 - cos);
                } else {
                    different.push(1.0 - cos);
                }
            }
        }
    }
    if same.is_empty() || different.is_empty() {
        return Err(set.error(format!(
            "{matched} of {total} detections match the ground truth of {}; too few for same- \
             and different-identity pairs",
            dataset.dir().display()
        )));
    }
    same.sort_by(f64::total_cmp);
    different.sort_by(f64::total_cmp);
    let quartiles = |v: &[f64]| [0.25, 0.5, 0.75].map(|q| v[((v.len() - 1) as f64 * q) as usize]);
    let admitted = |v: &[f64], g: f64| v.partition_point(|&d| d <= g) as f64 / v.len() as f64;
    let counts = by_namespace
        .values()
        .map(|items| nearest_counts(items))
        .fold(NearestCounts::default(), |a, b| NearestCounts {
            queries: a.queries + b.queries,
            candidates: a.candidates + b.candidates,
            appearance_right: a.appearance_right + b.appearance_right,
            position_queries: a.position_queries + b.position_queries,
            position_right: a.position_right + b.position_right,
        });
    let share = |n: usize, d: usize| if d == 0 { 0.0 } else { n as f64 / d as f64 };
    Ok(EmbeddingCheck {
        matched,
        detections: total,
        same_pairs: same.len(),
        different_pairs: different.len(),
        same_quartiles: quartiles(&same),
        different_quartiles: quartiles(&different),
        gates: gates
            .iter()
            .map(|&g| (g, admitted(&same, g), admitted(&different, g)))
            .collect(),
        nearest: NearestIdentity {
            queries: counts.queries,
            mean_candidates: share(counts.candidates, counts.queries),
            appearance_top1: share(counts.appearance_right, counts.queries),
            position_queries: counts.position_queries,
            position_top1: share(counts.position_right, counts.position_queries),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(v: &[f64]) -> Vec<f64> {
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        v.iter().map(|x| x / n).collect()
    }

    /// Three identities, two detections each; one detection of identity 3 looks like
    /// identity 1 and sits near identity 2. Every other detection is nearest its own.
    #[test]
    fn nearest_identity_counts_the_right_and_the_confused() {
        let items: Vec<Matched> = vec![
            (1, unit(&[1.0, 0.0, 0.0]), Some([0.0, 0.0, 0.0])),
            (1, unit(&[0.9, 0.1, 0.0]), Some([0.01, 0.0, 0.0])),
            (2, unit(&[0.0, 1.0, 0.0]), Some([1.0, 0.0, 0.0])),
            (2, unit(&[0.1, 0.9, 0.0]), Some([1.01, 0.0, 0.0])),
            (3, unit(&[0.0, 0.0, 1.0]), Some([2.0, 0.0, 0.0])),
            (3, unit(&[1.0, 0.0, 0.05]), Some([1.2, 0.0, 0.0])),
        ];
        let c = nearest_counts(&items);
        assert_eq!(c.queries, 6);
        assert_eq!(c.candidates, 18);
        // The odd detection of 3 is nearest 1 (cosine 0.997 to 1's mean, 0.05 to the other
        // detection of 3); that other one, ranked against the odd one as its own identity,
        // is at cosine distance 0.95 from it and 1.0 from 1 and 2: right. 5 of 6.
        assert_eq!(c.appearance_right, 5);
        // Positions: the odd one (x = 1.2) is nearer 2's mean (1.005) than 3's other
        // detection (2.0); that one (x = 2.0) is 0.8 from the odd one, 0.995 from 2: right.
        assert_eq!(c.position_queries, 6);
        assert_eq!(c.position_right, 5);
    }

    /// A plant with one identity ranks nothing; single-detection identities are skipped
    /// as queries but still compete as candidates; detections without a position are
    /// ranked by appearance only; ties count as wrong.
    #[test]
    fn nearest_identity_edge_cases() {
        let one: Vec<Matched> = vec![(1, vec![1.0, 0.0], None), (1, vec![1.0, 0.0], None)];
        assert_eq!(nearest_counts(&one), NearestCounts::default());
        let tie: Vec<Matched> = vec![
            (1, vec![1.0, 0.0], None),
            (1, vec![1.0, 0.0], Some([0.0; 3])),
            (2, vec![1.0, 0.0], Some([0.0; 3])),
        ];
        let c = nearest_counts(&tie);
        assert_eq!((c.queries, c.candidates, c.appearance_right), (2, 4, 0));
        // the positioned detection of 1 has no other positioned detection of 1
        assert_eq!((c.position_queries, c.position_right), (0, 0));
    }
}

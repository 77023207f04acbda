//! Association costs between tracks and detections, and gated Hungarian matching.
//!
//! A cost model fills a `tracks x detections` matrix (row-major, rows = tracks).
//! Pairs outside a gate get [`FORBIDDEN`]. [`gated_assignment`] then solves the
//! assignment exactly with the solver the metrics crate uses
//! ([`motdetr_geometry::linear_sum_assignment`]) and drops forbidden pairs.
//!
//! Because `FORBIDDEN` exceeds any sum of admissible costs, the solver first
//! maximises the number of admissible pairs and then minimises their total cost.
//! (Solving without the gate and discarding gated pairs afterwards, as SORT does,
//! can let one forbidden pair block a good admissible one.)

use crate::embedding::dots_into;
use crate::position_filter::PositionFilterParams;
use crate::prepared::PreparedFrame;
use crate::track::Track;
use crate::tracker::{Needs, Requirement};
use motdetr_geometry::{AssignmentError, linear_sum_assignment};
use nalgebra::Matrix3;

/// Cost of a pair outside a gate. Admissible costs are below 10 (cosine distance
/// <= 2, gated squared Mahalanobis <= 7.82), so 1e6 outweighs the sum of any
/// 10,000 of them, and stays exact in f64 next to them.
pub const FORBIDDEN: f64 = 1e6;

/// `chi2.ppf(0.95, df=3)`: the 95 % gate on a squared Mahalanobis distance in 3D,
/// as the authors' code writes it (7.8147). The group's earlier paper rounds it to
/// 7.82 ([`POSITION3D_GATE`]).
pub const CHI2_3D_95: f64 = 7.8147;

/// The Mahalanobis gate of the earlier 3D-position tracker, as published.
pub const POSITION3D_GATE: f64 = 7.82;

/// The paper's cosine-distance gate.
pub const COSINE_GATE: f64 = 0.8;

/// Reusable buffers of a cost model.
#[derive(Debug, Default, Clone)]
pub struct CostScratch {
    /// Per-track inverse innovation covariance `S^-1 = (P + R)^-1`.
    pub s_inv: Vec<Option<Matrix3<f64>>>,
    /// `[N]` dot products of one track's embedding with every detection's.
    pub dots: Vec<f32>,
}

impl CostScratch {
    pub fn capacity(&self) -> usize {
        self.s_inv.capacity() * 9 + self.dots.capacity()
    }

    /// Fills `dots` with the cosine similarities of `track` and every detection.
    fn similarities(&mut self, track: &[f32], frame: &PreparedFrame) {
        self.dots.clear();
        self.dots.resize(frame.len(), 0.0);
        dots_into(track, frame.embedding_matrix(), &mut self.dots);
    }
}

/// Cosine distance from a cosine similarity of unit vectors, in `[0, 2]`
/// (rounding can push the similarity a hair past +-1).
#[inline]
fn cosine_distance(similarity: f32) -> f64 {
    (1.0 - similarity as f64).clamp(0.0, 2.0)
}

/// A way of pricing a (track, detection) pair.
pub trait AssociationCost {
    fn name(&self) -> &'static str;
    fn needs(&self) -> Needs;
    /// Whether detection `d` can be associated (or start a track) at all.
    fn associable(&self, _frame: &PreparedFrame, _d: usize) -> bool {
        true
    }
    /// Fills `cost[t * dets.len() + j]` for track `t` and detection `dets[j]`.
    /// `cost` has exactly `tracks.len() * dets.len()` entries.
    fn fill(
        &self,
        tracks: &[Track],
        frame: &PreparedFrame,
        dets: &[usize],
        params: &PositionFilterParams,
        scratch: &mut CostScratch,
        cost: &mut [f64],
    );
}

/// The paper's cost: cosine distance between a track's smoothed embedding and a
/// detection's embedding, gated at `gate`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppearanceCost {
    pub gate: f64,
}

impl AssociationCost for AppearanceCost {
    fn name(&self) -> &'static str {
        "motdetr"
    }
    fn needs(&self) -> Needs {
        Needs {
            embedding: Requirement::Required,
            position: Requirement::UsedIfPresent,
        }
    }
    fn fill(
        &self,
        tracks: &[Track],
        frame: &PreparedFrame,
        dets: &[usize],
        _params: &PositionFilterParams,
        scratch: &mut CostScratch,
        cost: &mut [f64],
    ) {
        let n = dets.len();
        for (t, track) in tracks.iter().enumerate() {
            let row = &mut cost[t * n..(t + 1) * n];
            let Some(te) = &track.embedding else {
                row.fill(FORBIDDEN);
                continue;
            };
            scratch.similarities(te.unit(), frame);
            for (c, &d) in row.iter_mut().zip(dets) {
                *c = if frame.has_embedding(d) {
                    let dist = cosine_distance(scratch.dots[d]);
                    if dist <= self.gate { dist } else { FORBIDDEN }
                } else {
                    FORBIDDEN
                };
            }
        }
    }
}

/// The group's earlier method: squared Mahalanobis distance of the detection's 3D
/// position under the track's position filter, gated at `gate`.
///
/// A detection without a 3D position cannot be priced, so it is not associable:
/// it is dropped, neither matched nor starting a track (the reference pipeline
/// drops such detections before tracking).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionCost {
    pub gate: f64,
}

impl AssociationCost for PositionCost {
    fn name(&self) -> &'static str {
        "position3d"
    }
    fn needs(&self) -> Needs {
        Needs {
            embedding: Requirement::Unused,
            position: Requirement::Required,
        }
    }
    fn associable(&self, frame: &PreparedFrame, d: usize) -> bool {
        frame.position(d).is_some()
    }
    fn fill(
        &self,
        tracks: &[Track],
        frame: &PreparedFrame,
        dets: &[usize],
        params: &PositionFilterParams,
        scratch: &mut CostScratch,
        cost: &mut [f64],
    ) {
        fill_s_inv(tracks, params, scratch);
        let n = dets.len();
        for (t, track) in tracks.iter().enumerate() {
            let row = &mut cost[t * n..(t + 1) * n];
            match (&track.position, &scratch.s_inv[t]) {
                (Some(kf), Some(s_inv)) => {
                    for (c, &d) in row.iter_mut().zip(dets) {
                        let z = frame.position(d).expect("only associable detections");
                        let d2 = kf.mahalanobis_sq_with(s_inv, z);
                        *c = if d2 <= self.gate { d2 } else { FORBIDDEN };
                    }
                }
                _ => row.fill(FORBIDDEN),
            }
        }
    }
}

fn fill_s_inv(tracks: &[Track], params: &PositionFilterParams, scratch: &mut CostScratch) {
    scratch.s_inv.clear();
    scratch.s_inv.extend(tracks.iter().map(|t| {
        t.position
            .as_ref()
            .and_then(|kf| kf.innovation_inverse(params))
    }));
}

/// How the hybrid cost puts squared Mahalanobis distances on a `[0, 1]` scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum PositionNormalisation {
    /// The authors' code: divide by the largest squared distance in the whole
    /// `tracks x detections` matrix (gated pairs included, as an array's `max()`).
    ///
    /// Weakness: the scale depends on the other detections. One far detection (or
    /// a track unseen for long, whose distances are all small) rescales every
    /// pair, so a pair at the gate edge can cost almost nothing in the position
    /// term, and a frame with a single candidate pair always costs 1.
    #[cfg_attr(feature = "clap", value(name = "max"))]
    MatrixMax,
    /// Divide by the gate (7.8147): an admissible pair's term is its distance as a
    /// fraction of the gate, the same in every frame whatever else is detected.
    Gate,
}

/// The authors' hybrid cost:
/// `(1 - w) * d_M^2 / norm + w * (1 - cos)`, with the squared Mahalanobis distance
/// gated at `mahalanobis_gate` and the cosine distance at `cosine_gate`.
///
/// Pairs where the track or the detection has no 3D position get a position term
/// of 1 (the largest admissible value) and no Mahalanobis gate: such a detection
/// can still be associated by appearance, but it loses to any candidate whose
/// position fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridCost {
    /// `w`: 1 = appearance only (with the position gate still applied), 0 = position only.
    pub weight: f64,
    pub cosine_gate: f64,
    pub mahalanobis_gate: f64,
    pub normalisation: PositionNormalisation,
}

impl AssociationCost for HybridCost {
    fn name(&self) -> &'static str {
        "hybrid"
    }
    fn needs(&self) -> Needs {
        Needs {
            embedding: Requirement::Required,
            position: Requirement::UsedIfPresent,
        }
    }
    fn fill(
        &self,
        tracks: &[Track],
        frame: &PreparedFrame,
        dets: &[usize],
        params: &PositionFilterParams,
        scratch: &mut CostScratch,
        cost: &mut [f64],
    ) {
        fill_s_inv(tracks, params, scratch);
        let n = dets.len();
        // Pass 1: squared Mahalanobis distances (NaN marks "no position").
        let mut largest = 0.0f64;
        for (t, track) in tracks.iter().enumerate() {
            let row = &mut cost[t * n..(t + 1) * n];
            match (&track.position, &scratch.s_inv[t]) {
                (Some(kf), Some(s_inv)) => {
                    for (c, &d) in row.iter_mut().zip(dets) {
                        *c = match frame.position(d) {
                            Some(z) => {
                                let d2 = kf.mahalanobis_sq_with(s_inv, z);
                                largest = largest.max(d2);
                                d2
                            }
                            None => f64::NAN,
                        };
                    }
                }
                _ => row.fill(f64::NAN),
            }
        }
        let scale = match self.normalisation {
            PositionNormalisation::MatrixMax if largest > 0.0 => largest,
            // All distances zero (or none): any positive scale gives zero terms.
            PositionNormalisation::MatrixMax => 1.0,
            PositionNormalisation::Gate => self.mahalanobis_gate,
        };
        // Pass 2: combine with the cosine distance and gate.
        let w = self.weight;
        for (t, track) in tracks.iter().enumerate() {
            let row = &mut cost[t * n..(t + 1) * n];
            let Some(te) = &track.embedding else {
                row.fill(FORBIDDEN);
                continue;
            };
            scratch.similarities(te.unit(), frame);
            for (c, &d) in row.iter_mut().zip(dets) {
                let d2 = *c;
                let position_term = if d2.is_nan() {
                    1.0
                } else if d2 > self.mahalanobis_gate {
                    *c = FORBIDDEN;
                    continue;
                } else {
                    d2 / scale
                };
                if !frame.has_embedding(d) {
                    *c = FORBIDDEN;
                    continue;
                }
                let cos = cosine_distance(scratch.dots[d]);
                *c = if cos > self.cosine_gate {
                    FORBIDDEN
                } else {
                    (1.0 - w) * position_term + w * cos
                };
            }
        }
    }
}

/// Reusable buffers of [`gated_assignment`].
#[derive(Debug, Default, Clone)]
pub struct AssignmentScratch {
    rows: Vec<usize>,
    cols: Vec<usize>,
    col_live: Vec<bool>,
    compact: Vec<f64>,
}

impl AssignmentScratch {
    pub fn capacity(&self) -> usize {
        self.rows.capacity()
            + self.cols.capacity()
            + self.col_live.capacity()
            + self.compact.capacity()
    }
}

/// Exact gated assignment on a `rows x cols` cost matrix whose gated entries are
/// [`FORBIDDEN`]. Returns the admissible `(row, col)` pairs, sorted by row.
///
/// Rows and columns with no admissible entry are removed before solving: they
/// cannot take part in an admissible pair, so the optimum is unchanged, and with
/// a tight gate the problem that reaches the solver is much smaller than the
/// `tracks x detections` matrix.
pub fn gated_assignment(
    cost: &[f64],
    rows: usize,
    cols: usize,
    scratch: &mut AssignmentScratch,
) -> Result<Vec<(usize, usize)>, AssignmentError> {
    if cost.len() != rows * cols {
        return Err(AssignmentError::Shape {
            rows,
            cols,
            len: cost.len(),
        });
    }
    scratch.rows.clear();
    scratch.cols.clear();
    scratch.col_live.clear();
    scratch.col_live.resize(cols, false);
    for r in 0..rows {
        let row = &cost[r * cols..(r + 1) * cols];
        let mut any = false;
        for (c, &v) in row.iter().enumerate() {
            if v < FORBIDDEN {
                any = true;
                scratch.col_live[c] = true;
            }
        }
        if any {
            scratch.rows.push(r);
        }
    }
    scratch
        .cols
        .extend((0..cols).filter(|&c| scratch.col_live[c]));
    let (nr, nc) = (scratch.rows.len(), scratch.cols.len());
    if nr == 0 || nc == 0 {
        return Ok(Vec::new());
    }
    scratch.compact.clear();
    scratch.compact.reserve(nr * nc);
    for &r in &scratch.rows {
        let row = &cost[r * cols..(r + 1) * cols];
        scratch.compact.extend(scratch.cols.iter().map(|&c| row[c]));
    }
    let pairs = linear_sum_assignment(&scratch.compact, nr, nc, false)?;
    Ok(pairs
        .into_iter()
        .filter(|&(i, j)| scratch.compact[i * nc + j] < FORBIDDEN)
        .map(|(i, j)| (scratch.rows[i], scratch.cols[j]))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    const F: f64 = FORBIDDEN;

    #[test]
    fn gate_does_not_let_a_forbidden_pair_block_an_admissible_one() {
        // Cosine distances [[0.0, 0.7], [0.1, 0.9]] with gate 0.8. Solving ungated
        // picks (0,0)+(1,1) = 0.9 and then drops (1,1), matching one track; the
        // gated solver matches both: (0,1)+(1,0) = 0.8.
        let cost = [0.0, 0.7, 0.1, F];
        let mut s = AssignmentScratch::default();
        let pairs = gated_assignment(&cost, 2, 2, &mut s).unwrap();
        assert_eq!(pairs, vec![(0, 1), (1, 0)]);
        // Only track 0 admissible: it takes its best column.
        let cost = [0.5, 0.1, F, F];
        assert_eq!(gated_assignment(&cost, 2, 2, &mut s).unwrap(), vec![(0, 1)]);
    }

    #[test]
    fn compaction_keeps_indices() {
        let cost = [F, F, F, F, 0.2, F, F, F, F, F, F, 0.9];
        let mut s = AssignmentScratch::default();
        let pairs = gated_assignment(&cost, 3, 4, &mut s).unwrap();
        assert_eq!(pairs, vec![(1, 0), (2, 3)]);
        assert!(gated_assignment(&[F; 6], 2, 3, &mut s).unwrap().is_empty());
        assert!(gated_assignment(&[], 0, 3, &mut s).unwrap().is_empty());
    }
}

#[cfg(test)]
mod hybrid_tests {
    use super::*;
    use crate::detection::Detection;
    use crate::tracker::Tracker;
    use motdetr_geometry::BoxXywh;
    use nalgebra::Vector3;

    fn det(e: [f32; 2], p: [f64; 3]) -> Detection {
        Detection::boxed(BoxXywh::new(0.0, 0.0, 1.0, 1.0), 1.0)
            .with_embedding(e.to_vec())
            .with_position(Vector3::from(p))
    }

    /// The cost of (track 0, detection 0), alone and next to a far detection.
    fn cost_with_and_without_far(normalisation: PositionNormalisation) -> (f64, f64) {
        let params = PositionFilterParams::default();
        let model = HybridCost {
            weight: 0.5,
            cosine_gate: COSINE_GATE,
            mahalanobis_gate: CHI2_3D_95,
            normalisation,
        };
        let track = Track::start(1, 1, Some(&[1.0, 0.0]), Some(&Vector3::zeros()), &params);
        let near = det([1.0, 0.1], [0.1, 0.0, 0.0]);
        let far = det([0.0, 1.0], [3.0, 0.0, 0.0]);
        let cost_of = |dets: &[Detection]| {
            let mut frame = PreparedFrame::default();
            let mut dim = None;
            frame
                .prepare("hybrid", 2, dets, model.needs(), &mut dim)
                .unwrap();
            let idx: Vec<usize> = (0..dets.len()).collect();
            let mut cost = vec![0.0; dets.len()];
            model.fill(
                std::slice::from_ref(&track),
                &frame,
                &idx,
                &params,
                &mut CostScratch::default(),
                &mut cost,
            );
            cost[0]
        };
        (cost_of(std::slice::from_ref(&near)), cost_of(&[near, far]))
    }

    #[test]
    fn matrix_max_rescales_with_the_other_detections_and_gate_does_not() {
        // Alone, the only pair is the matrix maximum: position term 1, whatever
        // its distance. Next to a far detection (itself gated out) the same pair's
        // term shrinks to almost nothing.
        let (alone, crowded) = cost_with_and_without_far(PositionNormalisation::MatrixMax);
        let cos = 1.0 - 1.0 / (1.0f64 + 0.01).sqrt();
        assert!((alone - (0.5 * 1.0 + 0.5 * cos)).abs() < 1e-6, "{alone}");
        assert!(crowded < alone - 0.4, "{crowded} vs {alone}");
        // Fixed scale: d^2 = 0.01 / 0.02 = 0.5, term 0.5 / 7.8147, in both frames.
        let (alone, crowded) = cost_with_and_without_far(PositionNormalisation::Gate);
        let want = 0.5 * (0.5 / CHI2_3D_95) + 0.5 * cos;
        assert!((alone - want).abs() < 1e-6 && (crowded - want).abs() < 1e-6);
    }

    #[test]
    fn weight_one_hybrid_equals_appearance_inside_the_gate() {
        let mut hybrid = crate::HybridTracker::new(crate::HybridConfig {
            weight: 1.0,
            ..crate::HybridConfig::default()
        })
        .unwrap();
        let mut appearance = crate::MotDetrTracker::new(crate::MotDetrConfig::default()).unwrap();
        let frames = [
            vec![
                det([1.0, 0.0], [0.0, 0.0, 0.0]),
                det([0.0, 1.0], [0.2, 0.0, 0.0]),
            ],
            vec![
                det([0.1, 1.0], [0.21, 0.0, 0.0]),
                det([1.0, 0.1], [0.01, 0.0, 0.0]),
            ],
        ];
        for (k, f) in frames.iter().enumerate() {
            let a = hybrid.step(k as u32 + 1, f).unwrap();
            let b = appearance.step(k as u32 + 1, f).unwrap();
            assert_eq!(a.assignments, b.assignments);
        }
    }
}

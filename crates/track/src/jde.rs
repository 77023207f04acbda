//! FairMOT's tracker (Zhang et al. 2021): the JDE association as FairMOT publishes
//! it (`src/lib/tracker/multitracker.py`, `JDETracker.update`), written anew.
//!
//! Per frame:
//! 1. Detections with `score <= conf_thres` are dropped (`dets[:, 4] > conf_thres`).
//! 2. **Embedding stage.** The pool (tracked and lost tracks, not the unconfirmed
//!    ones) is predicted with its box Kalman filter ([`XyahFilter`]; a lost
//!    track's height velocity is zeroed first). Cost = cosine distance between the
//!    track's smoothed embedding and the detection's, fused with the motion
//!    (`fuse_motion`): a pair whose squared Mahalanobis distance exceeds
//!    `gating_threshold` is forbidden, otherwise
//!    `cost = lambda * cosine + (1 - lambda) * mahalanobis`
//!    ([`JdeMotion::AppearanceOnly`] keeps the cosine alone). Linear assignment
//!    with `embedding_thresh`. A matched lost track is re-found with its id.
//! 3. **IoU stage.** The pool's unmatched *tracked* tracks (lost ones stay lost)
//!    against the remaining detections, cost `1 - IoU` of the predicted box,
//!    threshold `iou_thresh`. Tracked tracks still unmatched become lost.
//! 4. **Unconfirmed stage.** Tracks started in an earlier frame and seen only once
//!    (not predicted, as published) against the rest, `1 - IoU`, threshold
//!    `unconfirmed_iou_thresh`; an unmatched unconfirmed track is removed.
//! 5. **New tracks** from the remaining detections with `score >= det_thresh`.
//!    They are unconfirmed, except in the tracker's first step, where FairMOT
//!    activates them at once (`frame_id == 1`), or with
//!    [`JdeConfig::activate_at_birth`].
//! 6. Lost tracks unseen for more than `max_time_lost` frames are removed.
//! 7. **Duplicates.** A tracked and a lost track whose boxes have `1 - IoU <
//!    duplicate_iou_distance` are duplicates; the one tracked for fewer frames
//!    (`last - first`) goes, the tracked one on a tie.
//!
//! Linear assignment with a threshold is `lap.lapjv(cost, extend_cost=True,
//! cost_limit=thresh)`: every row and column may stay unmatched at a cost of
//! `thresh / 2`, so the solver minimises `sum (c - thresh)` over the pairs it keeps,
//! only pairs with `c < thresh` are worth keeping, and it prefers several
//! admissible pairs to one cheaper one. [`thresholded_assignment`] solves exactly
//! that problem with [`linear_sum_assignment`].
//!
//! Reported: tracked, activated tracks (FairMOT's `output_stracks`), with the
//! detection's box as every tracker here reports (FairMOT writes the filtered box).
//! A new unconfirmed track is not reported in its first frame, a lost one not at all.
//! `tracks()` holds every live track: unconfirmed, tracked and lost.
//!
//! Differences from the published code, all without effect on the association:
//! * IoU is the continuous one ([`iou_xywh`]); FairMOT's `cython_bbox` adds one
//!   pixel to widths and heights (a pixel-grid convention, negligible for boxes of
//!   tens of pixels).
//! * Removed tracks are forgotten. FairMOT keeps every removed track in a list
//!   that grows with the sequence, only to subtract it by id from the lost list;
//!   ids are never reused, so nothing is lost by not keeping them.
//! * A lost track past `max_time_lost` is removed in that frame. FairMOT subtracts
//!   the removed list before extending it with the frame's removals, so such a
//!   track stays in its lost list (and the next frame's pool) one frame longer.
//! * Frame numbers, not step counts, measure `max_time_lost` and track age (the
//!   same when every frame is stepped, which [`Tracker`] asks for).

use crate::detection::Detection;
use crate::embedding::dot;
use crate::error::{ConfigError, TrackError};
use crate::gated_tracker::{check_filter, check_frame};
use crate::position_filter::PositionFilterParams;
use crate::prepared::PreparedFrame;
use crate::track::Track;
use crate::tracker::{Assignment, Footprint, FrameAssociations, Needs, Requirement, Tracker};
use crate::xyah_filter::{CHI2_4D_95, XyahFilter};
use motdetr_geometry::{AssignmentError, BoxXywh, iou_xywh, linear_sum_assignment};

/// Settings of [`JdeTracker`]. `Default` is FairMOT's published configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JdeConfig {
    /// Detections with a score at or below this are dropped before association
    /// (`opt.conf_thres`, 0.4, `opts.py`; the test is `score > conf_thres`).
    pub conf_thres: f64,
    /// Smallest score that starts a track (`JDETracker.det_thresh`, which FairMOT
    /// sets to `opt.conf_thres` = 0.4).
    pub det_thresh: f64,
    /// Weight of the embedding distance in the fused cost (`fuse_motion`'s
    /// `lambda_`, 0.98); the squared Mahalanobis distance gets `1 - lambda`.
    pub motion_lambda: f64,
    /// Largest admissible squared Mahalanobis distance of a detection's box from a
    /// track's prediction (`kalman_filter.chi2inv95[4]`, 9.4877).
    pub gating_threshold: f64,
    /// Threshold of the embedding stage's assignment (`linear_assignment(dists,
    /// thresh=0.4)`, the first call in `update`).
    pub embedding_thresh: f64,
    /// Threshold on `1 - IoU` of the tracked tracks' IoU stage (`thresh=0.5`).
    pub iou_thresh: f64,
    /// Threshold on `1 - IoU` of the unconfirmed tracks' stage (`thresh=0.7`).
    pub unconfirmed_iou_thresh: f64,
    /// Tracked and lost tracks with `1 - IoU` below this are duplicates
    /// (`remove_duplicate_stracks`, `pdist < 0.15`).
    pub duplicate_iou_distance: f64,
    /// A lost track unseen for more than this many frames is removed
    /// (`max_time_lost = int(frame_rate / 30 * opt.track_buffer)`, 30 at 30 fps).
    pub max_time_lost: u32,
    /// Weight of the old feature in the embedding moving average
    /// (`STrack.alpha`, 0.9); the result is renormalised.
    pub feature_alpha: f64,
    /// Activate every new track at birth, as FairMOT does only in its first frame
    /// (`false`, published). An unconfirmed track is not reported in its first
    /// frame and is removed if its second frame does not confirm it; between random
    /// viewpoints most objects are seen in one or two consecutive views, so the
    /// published rule hides most of them (like SORT's `min_hits`, see
    /// [`crate::SortConfig`]). `true` reports a track from its first detection
    /// and keeps it for re-finding by embedding like any other.
    pub activate_at_birth: bool,
    /// What the embedding stage's cost holds besides the embedding distance
    /// ([`JdeMotion::Fused`], published).
    pub motion: JdeMotion,
    /// The map's 3D filter (fed by detections' positions when present; not used
    /// for association).
    pub filter: PositionFilterParams,
}

impl Default for JdeConfig {
    fn default() -> Self {
        Self {
            conf_thres: 0.4,
            det_thresh: 0.4,
            motion_lambda: 0.98,
            gating_threshold: CHI2_4D_95,
            embedding_thresh: 0.4,
            iou_thresh: 0.5,
            unconfirmed_iou_thresh: 0.7,
            duplicate_iou_distance: 0.15,
            max_time_lost: 30,
            feature_alpha: 0.9,
            activate_at_birth: false,
            motion: JdeMotion::Fused,
            filter: PositionFilterParams::default(),
        }
    }
}

impl JdeConfig {
    fn check(&self) -> Result<(), ConfigError> {
        let finite = |field, v: f64| {
            ConfigError::check(
                field,
                v,
                v.is_finite(),
                "must be finite (a score threshold)",
            )
        };
        let unit = |field, v: f64| {
            ConfigError::check(field, v, (0.0..=1.0).contains(&v), "must be in [0, 1]")
        };
        finite("conf_thres", self.conf_thres)?;
        finite("det_thresh", self.det_thresh)?;
        unit("motion_lambda", self.motion_lambda)?;
        ConfigError::check(
            "gating_threshold",
            self.gating_threshold,
            self.gating_threshold.is_finite() && self.gating_threshold >= 0.0,
            "must be finite and >= 0",
        )?;
        ConfigError::check(
            "embedding_thresh",
            self.embedding_thresh,
            self.embedding_thresh.is_finite() && self.embedding_thresh >= 0.0,
            "must be finite and >= 0",
        )?;
        // 1 - IoU lies in [0, 1]: a threshold above 1 would pair disjoint boxes.
        unit("iou_thresh", self.iou_thresh)?;
        unit("unconfirmed_iou_thresh", self.unconfirmed_iou_thresh)?;
        unit("duplicate_iou_distance", self.duplicate_iou_distance)?;
        unit("feature_alpha", self.feature_alpha)?;
        check_filter(&self.filter)
    }
}

/// The motion term of [`JdeTracker`]'s embedding stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum JdeMotion {
    /// FairMOT's `fuse_motion`: a pair whose box is farther than `gating_threshold`
    /// (squared Mahalanobis) from the track's prediction is forbidden, the others cost
    /// `lambda * cosine + (1 - lambda) * mahalanobis`. The filter's noise is a few per
    /// cent of the box height a frame, so a box that jumps more than about its own
    /// size between frames is never matched by embedding: video's assumption.
    #[default]
    Fused,
    /// The cosine distance alone, no gate: for views far apart, where a fruit's box
    /// moves by more than its size between frames (the Real-Sort and random sequences
    /// here). The IoU stages are unchanged.
    AppearanceOnly,
}

impl JdeMotion {
    /// `fused`, `appearance_only` (as in `eval.json`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Fused => "fused",
            Self::AppearanceOnly => "appearance_only",
        }
    }
}

/// Where a [`JdeTracker`] track stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JdeTrackState {
    /// Started in a later frame than the first and not matched since: not
    /// reported, removed if unmatched in its next frame.
    Unconfirmed,
    /// Matched in its last frame (or started in the first), reported.
    Tracked,
    /// Missed; kept for re-finding by embedding for `max_time_lost` frames.
    Lost,
}

/// Which step of [`JdeTracker::step`] placed a detection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JdeStage {
    /// Fused embedding + motion cost, tracked or lost track.
    Embedding,
    /// IoU with a tracked track's predicted box.
    Iou,
    /// IoU with an unconfirmed track.
    Unconfirmed,
    /// Started a track.
    New,
}

/// Per-track FairMOT state, `motion[i]` beside `tracks[i]`.
#[derive(Debug, Clone, PartialEq)]
struct Motion {
    filter: XyahFilter,
    lost: bool,
    /// FairMOT's `is_activated`: matched at least once after its start (or started
    /// in the first step).
    activated: bool,
}

impl Motion {
    fn state(&self) -> JdeTrackState {
        match (self.lost, self.activated) {
            (true, _) => JdeTrackState::Lost,
            (false, true) => JdeTrackState::Tracked,
            (false, false) => JdeTrackState::Unconfirmed,
        }
    }
}

/// FairMOT's JDE tracker.
#[derive(Debug, Clone)]
pub struct JdeTracker {
    config: JdeConfig,
    tracks: Vec<Track>,
    motion: Vec<Motion>,
    next_id: u64,
    last_frame: Option<u32>,
    steps: u64,
    dim: Option<usize>,
    // Per-frame buffers, reused.
    prepared: PreparedFrame,
    /// Detection indices not yet placed.
    remaining: Vec<usize>,
    /// Track indices taking part in a stage (rows of the cost matrix).
    rows: Vec<usize>,
    unconfirmed: Vec<usize>,
    /// Tracks lost before this frame.
    was_lost: Vec<bool>,
    removed: Vec<bool>,
    /// `placed[d]`: the track detection `d` went to.
    placed: Vec<Option<usize>>,
    stages: Vec<Option<JdeStage>>,
    cost: Vec<f64>,
    solver: Vec<f64>,
}

impl JdeTracker {
    pub fn new(config: JdeConfig) -> Result<Self, ConfigError> {
        config.check()?;
        Ok(Self {
            config,
            tracks: Vec::new(),
            motion: Vec::new(),
            next_id: 1,
            last_frame: None,
            steps: 0,
            dim: None,
            prepared: PreparedFrame::default(),
            remaining: Vec::new(),
            rows: Vec::new(),
            unconfirmed: Vec::new(),
            was_lost: Vec::new(),
            removed: Vec::new(),
            placed: Vec::new(),
            stages: Vec::new(),
            cost: Vec::new(),
            solver: Vec::new(),
        })
    }

    pub fn config(&self) -> &JdeConfig {
        &self.config
    }

    /// The state of the live track `id`; `None` when there is none (never
    /// started, or removed).
    pub fn state(&self, id: u64) -> Option<JdeTrackState> {
        let i = self.tracks.iter().position(|t| t.id == id)?;
        Some(self.motion[i].state())
    }

    /// How each detection of the last step was placed (`None`: dropped under
    /// `conf_thres`, left without a track under `det_thresh`, or its track was
    /// removed as a duplicate).
    pub fn last_stages(&self) -> &[Option<JdeStage>] {
        &self.stages
    }

    /// The box filter's current box of track `id` (predicted for a lost track).
    pub fn filtered_box(&self, id: u64) -> Option<BoxXywh> {
        let i = self.tracks.iter().position(|t| t.id == id)?;
        self.motion[i].filter.state_box()
    }

    /// Matches detection `d` to track `i` (FairMOT's `update` / `re_activate`).
    fn absorb(&mut self, i: usize, d: usize, frame: u32, bbox: BoxXywh, stage: JdeStage) {
        let m = &mut self.motion[i];
        m.filter.update(bbox);
        m.lost = false;
        m.activated = true;
        let t = &mut self.tracks[i];
        t.absorb(frame, None, self.prepared.position(d), &self.config.filter);
        if let Some(unit) = self.prepared.embedding(d) {
            match &mut t.embedding {
                Some(e) => e.update_with_weight(unit, self.config.feature_alpha as f32),
                None => t.embedding = Some(crate::embedding::SmoothedEmbedding::new(unit)),
            }
        }
        self.placed[d] = Some(i);
        self.stages[d] = Some(stage);
    }

    /// Solves the stage whose cost matrix is in `self.cost` (rows `self.rows`,
    /// columns `self.remaining`), places the matched detections, and leaves the
    /// unmatched ones in `self.remaining`. Returns the matched rows' flags.
    fn solve_stage(
        &mut self,
        frame: u32,
        detections: &[Detection],
        thresh: f64,
        stage: JdeStage,
    ) -> Result<Vec<bool>, TrackError> {
        let (nr, nc) = (self.rows.len(), self.remaining.len());
        let pairs = thresholded_assignment(&self.cost, nr, nc, thresh, &mut self.solver)
            .map_err(|error| TrackError::Assignment { frame, error })?;
        let mut row_matched = vec![false; nr];
        for &(r, c) in &pairs {
            row_matched[r] = true;
            let (i, d) = (self.rows[r], self.remaining[c]);
            self.absorb(i, d, frame, detections[d].bbox, stage);
        }
        let placed = &self.placed;
        self.remaining.retain(|&d| placed[d].is_none());
        Ok(row_matched)
    }

    /// `1 - IoU` between the filters' boxes of `self.rows` and the remaining
    /// detections (1 where a filter's box has collapsed).
    fn fill_iou_cost(&mut self, detections: &[Detection]) {
        self.cost.clear();
        for &i in &self.rows {
            let b = self.motion[i].filter.state_box();
            self.cost.extend(self.remaining.iter().map(|&d| match b {
                Some(b) => 1.0 - iou_xywh(b, detections[d].bbox),
                None => 1.0,
            }));
        }
    }
}

/// FairMOT's `linear_assignment(cost, thresh)` (`lap.lapjv` with `extend_cost`
/// and `cost_limit = thresh`): the pairs of a one-to-one matching that minimises
/// `sum (cost - thresh)` over its pairs, all with `cost < thresh`. Infinite and
/// NaN costs are forbidden pairs. `cost` is row-major `rows x cols`; `scratch` is
/// a reusable buffer.
pub fn thresholded_assignment(
    cost: &[f64],
    rows: usize,
    cols: usize,
    thresh: f64,
    scratch: &mut Vec<f64>,
) -> Result<Vec<(usize, usize)>, AssignmentError> {
    if rows == 0 || cols == 0 {
        return Ok(Vec::new());
    }
    // Leaving a row and a column unmatched costs thresh / 2 each, i.e. a pair is
    // worth `c - thresh`; a pair at or above the threshold is worth nothing, so
    // 0 there gives the same optimum over a full rectangular assignment.
    scratch.clear();
    scratch.extend(
        cost.iter()
            .map(|&c| if c < thresh { c - thresh } else { 0.0 }),
    );
    if scratch.iter().all(|&c| c == 0.0) {
        return Ok(Vec::new());
    }
    let mut pairs = linear_sum_assignment(scratch, rows, cols, false)?;
    pairs.retain(|&(r, c)| cost[r * cols + c] < thresh);
    Ok(pairs)
}

impl Tracker for JdeTracker {
    fn name(&self) -> &'static str {
        "jde"
    }

    fn needs(&self) -> Needs {
        Needs {
            embedding: Requirement::Required,
            position: Requirement::UsedIfPresent,
        }
    }

    fn step(
        &mut self,
        frame: u32,
        detections: &[Detection],
    ) -> Result<FrameAssociations, TrackError> {
        check_frame(frame, self.last_frame)?;
        self.prepared
            .prepare("jde", frame, detections, self.needs(), &mut self.dim)?;
        // Nothing below fails on validated input (costs are finite or forbidden
        // by construction; the solver's error is kept for the contract's sake).
        self.last_frame = Some(frame);
        self.steps = self.steps.saturating_add(1);
        let first_step = self.steps == 1;
        let config = self.config;
        let nd = detections.len();

        self.remaining.clear();
        self.remaining
            .extend((0..nd).filter(|&d| detections[d].score > config.conf_thres));
        self.placed.clear();
        self.placed.resize(nd, None);
        self.stages.clear();
        self.stages.resize(nd, None);
        self.was_lost.clear();
        self.was_lost.extend(self.motion.iter().map(|m| m.lost));

        // The pool: tracked (activated) then lost, each in creation order.
        self.unconfirmed.clear();
        self.rows.clear();
        for (i, m) in self.motion.iter().enumerate() {
            match m.state() {
                JdeTrackState::Unconfirmed => self.unconfirmed.push(i),
                JdeTrackState::Tracked => self.rows.push(i),
                JdeTrackState::Lost => {}
            }
        }
        self.rows
            .extend((0..self.motion.len()).filter(|&i| self.motion[i].lost));
        for &i in &self.rows {
            let m = &mut self.motion[i];
            if m.lost {
                // multi_predict: a lost track's height velocity is zeroed (and stays so).
                m.filter.mean[7] = 0.0;
            }
            m.filter.predict();
        }
        for t in &mut self.tracks {
            t.predict(&config.filter);
        }

        // Stage 1: embedding distance fused with the motion gate.
        self.cost.clear();
        for &i in &self.rows {
            let smooth = self.tracks[i]
                .embedding
                .as_ref()
                .expect("every JDE track has an embedding (Required)")
                .unit();
            let filter = &self.motion[i].filter;
            for &d in &self.remaining {
                let unit = self
                    .prepared
                    .embedding(d)
                    .expect("validated: embeddings are required");
                let cosine = || (1.0 - dot(smooth, unit) as f64).max(0.0);
                self.cost.push(match config.motion {
                    JdeMotion::AppearanceOnly => cosine(),
                    JdeMotion::Fused => {
                        // Gated pairs need no embedding distance, as published.
                        let gating = filter.gating_distance(detections[d].bbox);
                        if gating > config.gating_threshold {
                            f64::INFINITY
                        } else {
                            config.motion_lambda * cosine() + (1.0 - config.motion_lambda) * gating
                        }
                    }
                });
            }
        }
        let matched = self.solve_stage(
            frame,
            detections,
            config.embedding_thresh,
            JdeStage::Embedding,
        )?;

        // Stage 2: the pool's unmatched tracked (not lost) tracks, by IoU.
        let pool = std::mem::take(&mut self.rows);
        self.rows.extend(
            pool.iter()
                .zip(&matched)
                .filter(|&(&i, &m)| !m && !self.was_lost[i])
                .map(|(&i, _)| i),
        );
        self.fill_iou_cost(detections);
        let matched = self.solve_stage(frame, detections, config.iou_thresh, JdeStage::Iou)?;
        for (&i, &m) in self.rows.iter().zip(&matched) {
            if !m {
                self.motion[i].lost = true;
            }
        }

        // Stage 3: unconfirmed tracks, by IoU of their (unpredicted) boxes.
        self.removed.clear();
        self.removed.resize(self.tracks.len(), false);
        std::mem::swap(&mut self.rows, &mut self.unconfirmed);
        self.fill_iou_cost(detections);
        let matched = self.solve_stage(
            frame,
            detections,
            config.unconfirmed_iou_thresh,
            JdeStage::Unconfirmed,
        )?;
        for (&i, &m) in self.rows.iter().zip(&matched) {
            if !m {
                self.removed[i] = true;
            }
        }

        // Stage 4: new tracks.
        for k in 0..self.remaining.len() {
            let d = self.remaining[k];
            if detections[d].score < config.det_thresh {
                continue;
            }
            let id = self.next_id;
            self.next_id += 1;
            self.tracks.push(Track::start(
                id,
                frame,
                self.prepared.embedding(d),
                self.prepared.position(d),
                &config.filter,
            ));
            self.motion.push(Motion {
                filter: XyahFilter::new(detections[d].bbox),
                lost: false,
                activated: first_step || config.activate_at_birth,
            });
            self.removed.push(false);
            self.placed[d] = Some(self.tracks.len() - 1);
            self.stages[d] = Some(JdeStage::New);
        }

        // Step 5: lost tracks (lost before this frame, not re-found) too old.
        for (i, t) in self.tracks.iter().enumerate().take(self.was_lost.len()) {
            if self.was_lost[i]
                && self.motion[i].lost
                && frame - t.last_frame > config.max_time_lost
            {
                self.removed[i] = true;
            }
        }

        // Duplicates between tracked (unconfirmed included) and lost tracks, each
        // decided on the boxes before any of them is removed, as published.
        let n = self.tracks.len();
        let mut duplicate = vec![false; n];
        for p in (0..n).filter(|&p| !self.removed[p] && !self.motion[p].lost) {
            let Some(bp) = self.motion[p].filter.state_box() else {
                continue;
            };
            for q in (0..n).filter(|&q| !self.removed[q] && self.motion[q].lost) {
                let Some(bq) = self.motion[q].filter.state_box() else {
                    continue;
                };
                if 1.0 - iou_xywh(bp, bq) < config.duplicate_iou_distance {
                    let age = |t: &Track| t.last_frame - t.first_frame;
                    if age(&self.tracks[p]) > age(&self.tracks[q]) {
                        duplicate[q] = true;
                    } else {
                        duplicate[p] = true;
                    }
                }
            }
        }
        for (r, d) in self.removed.iter_mut().zip(&duplicate) {
            *r |= *d;
        }

        let mut assignments: Vec<Option<Assignment>> = vec![None; nd];
        for (d, slot) in assignments.iter_mut().enumerate() {
            match self.placed[d] {
                Some(i) if !self.removed[i] => {
                    *slot = Some(Assignment {
                        track_id: self.tracks[i].id,
                        new_track: self.stages[d] == Some(JdeStage::New),
                        reported: self.motion[i].activated,
                    })
                }
                Some(_) => self.stages[d] = None,
                None => {}
            }
        }

        let mut flags = self.removed.iter();
        self.tracks
            .retain(|_| !*flags.next().expect("one flag per track"));
        let mut flags = self.removed.iter();
        self.motion
            .retain(|_| !*flags.next().expect("one flag per track"));
        Ok(FrameAssociations { frame, assignments })
    }

    fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    fn footprint(&self) -> Footprint {
        Footprint {
            tracks: self.tracks.len(),
            scratch_elements: self.prepared.capacity()
                + self.remaining.capacity()
                + self.rows.capacity()
                + self.unconfirmed.capacity()
                + self.was_lost.capacity()
                + self.removed.capacity()
                + self.placed.capacity()
                + self.stages.capacity()
                + self.cost.capacity()
                + self.solver.capacity(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholded_assignment_is_lapjv_with_a_cost_limit() {
        let mut scratch = Vec::new();
        // Solving first and thresholding after would pick (0, 1) + (1, 0) (sum 0.85
        // against 1.0) and then drop (0, 1) = 0.5, keeping only (1, 0). With the
        // cost limit, (0, 0) alone is worth 0.1 - 0.4 = -0.3, (1, 0) alone -0.05.
        let cost = [0.1, 0.5, 0.35, 0.9];
        let pairs = thresholded_assignment(&cost, 2, 2, 0.4, &mut scratch).unwrap();
        assert_eq!(pairs, vec![(0, 0)]);
        // Two admissible pairs beat one cheaper pair: -0.1 - 0.25 < -0.3.
        let cost = [0.1, 0.3, 0.15, f64::INFINITY];
        let pairs = thresholded_assignment(&cost, 2, 2, 0.4, &mut scratch).unwrap();
        assert_eq!(pairs, vec![(0, 1), (1, 0)]);
        // Nothing under the threshold, forbidden pairs, empty sides.
        let cost = [0.4, f64::INFINITY, f64::NAN, 7.0];
        assert!(
            thresholded_assignment(&cost, 2, 2, 0.4, &mut scratch)
                .unwrap()
                .is_empty()
        );
        assert!(
            thresholded_assignment(&[], 0, 3, 0.4, &mut scratch)
                .unwrap()
                .is_empty()
        );
        // Rectangular.
        let cost = [0.9, 0.2, 0.3];
        let pairs = thresholded_assignment(&cost, 1, 3, 0.5, &mut scratch).unwrap();
        assert_eq!(pairs, vec![(0, 1)]);
    }

    #[test]
    fn a_lost_tracks_height_velocity_is_zeroed_before_predicting() {
        let mut t = JdeTracker::new(JdeConfig::default()).unwrap();
        let e = vec![1.0f32, 0.0];
        let grow = |h: f64| {
            Detection::boxed(BoxXywh::new(100.0, 100.0, h, h), 0.9).with_embedding(e.clone())
        };
        for (frame, h) in (1..=10).zip((0..).map(|k| 30.0 + 2.0 * k as f64)) {
            t.step(frame, &[grow(h)]).unwrap();
        }
        assert!(t.motion[0].filter.mean[7] > 1.0, "vh learned");
        t.step(11, &[]).unwrap();
        // Frame 11 predicted it as tracked (vh kept), then it became lost.
        let h11 = t.motion[0].filter.mean[3];
        t.step(12, &[]).unwrap();
        assert_eq!(t.motion[0].filter.mean[7], 0.0);
        assert_eq!(
            t.motion[0].filter.mean[3], h11,
            "no height change once lost"
        );
    }
}

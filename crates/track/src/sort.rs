//! SORT (Bewley et al. 2016): box Kalman filter + IoU Hungarian.
//!
//! Per frame: predict every track's box; IoU between predicted boxes and
//! detections; Hungarian on `-IoU`; pairs with `IoU < min_iou` are discarded
//! after solving (SORT's rule, unlike the gated trackers, which gate before
//! solving); matched tracks are updated, unmatched detections start tracks,
//! tracks unseen for more than `max_age` frames are deleted. A track is reported
//! when it was updated this frame and has a hit streak of at least `min_hits`
//! (or the sequence is still in its first `min_hits` frames).
//!
//! Defaults for this static-scene, camera-jump setting (Bewley's are
//! `max_age = 1`, `min_hits = 3`, `min_iou = 0.3`):
//! * `min_iou = 0.3`, as published.
//! * `min_hits = 0` (SORT's streak does not count the creating detection, so this
//!   reports every track from its first detection): `min_hits = 3` hides a track
//!   until its fourth consecutive detection, a false-positive filter for 30 fps
//!   video. Between random viewpoints most objects are seen in only one or two
//!   consecutive views, so it would remove most true detections from the output and
//!   measure detection loss rather than association.
//! * `max_age = 3`: long enough for a tomato hidden by a leaf for a frame or two in
//!   a sorted sequence to be re-found by IoU; a track extrapolated further under a
//!   constant-velocity model after camera jumps is noise. SORT must delete tracks:
//!   nearly every detection after a jump starts a new one, so with no deletion its
//!   track list (and cost matrix) would grow with the sequence length.
//!   With the deletion, live tracks are at most `(max_age + 1)` times the number of
//!   detections per frame.

use crate::box_filter::BoxFilter;
use crate::detection::Detection;
use crate::error::{ConfigError, TrackError};
use crate::gated_tracker::check_frame;
use crate::position_filter::PositionFilterParams;
use crate::prepared::PreparedFrame;
use crate::track::Track;
use crate::tracker::{Assignment, Footprint, FrameAssociations, Needs, Requirement, Tracker};
use motdetr_geometry::{iou_xywh, linear_sum_assignment};

/// Settings of [`SortTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SortConfig {
    pub min_iou: f64,
    /// Delete a track after this many frames without a detection.
    pub max_age: u32,
    /// Hit streak needed before a track is reported. As in SORT, the streak
    /// counts updates after the creating detection, so 0 reports a track from
    /// its first detection and 3 (Bewley's default) from its fourth.
    pub min_hits: u32,
    /// The map's 3D filter (fed by detections' positions when present).
    pub filter: PositionFilterParams,
}

impl Default for SortConfig {
    fn default() -> Self {
        Self {
            min_iou: 0.3,
            max_age: 3,
            min_hits: 0,
            filter: PositionFilterParams::default(),
        }
    }
}

/// SORT's per-track counters.
#[derive(Debug, Clone, PartialEq)]
struct Motion {
    filter: BoxFilter,
    time_since_update: u32,
    hit_streak: u32,
}

/// The SORT tracker.
#[derive(Debug, Clone)]
pub struct SortTracker {
    config: SortConfig,
    tracks: Vec<Track>,
    /// `motion[i]` belongs to `tracks[i]`.
    motion: Vec<Motion>,
    next_id: u64,
    last_frame: Option<u32>,
    frames_seen: u32,
    prepared: PreparedFrame,
    cost: Vec<f64>,
    keep: Vec<bool>,
    dim: Option<usize>,
}

impl SortTracker {
    pub fn new(config: SortConfig) -> Result<Self, ConfigError> {
        ConfigError::check(
            "min_iou",
            config.min_iou,
            (0.0..=1.0).contains(&config.min_iou),
            "must be in [0, 1]",
        )?;
        Ok(Self {
            config,
            tracks: Vec::new(),
            motion: Vec::new(),
            next_id: 1,
            last_frame: None,
            frames_seen: 0,
            prepared: PreparedFrame::default(),
            cost: Vec::new(),
            keep: Vec::new(),
            dim: None,
        })
    }
}

impl Tracker for SortTracker {
    fn name(&self) -> &'static str {
        "sort"
    }

    fn needs(&self) -> Needs {
        Needs {
            embedding: Requirement::Unused,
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
            .prepare("sort", frame, detections, self.needs(), &mut self.dim)?;
        self.last_frame = Some(frame);
        self.frames_seen = self.frames_seen.saturating_add(1);

        for (t, m) in self.tracks.iter_mut().zip(&mut self.motion) {
            m.filter.predict();
            if m.time_since_update > 0 {
                m.hit_streak = 0;
            }
            m.time_since_update = m.time_since_update.saturating_add(1);
            t.predict(&self.config.filter);
        }

        // Cost = -IoU, rows = tracks. A collapsed predicted box has IoU 0.
        let (nt, nd) = (self.tracks.len(), detections.len());
        self.cost.clear();
        for m in &self.motion {
            let predicted = m.filter.state_box();
            self.cost.extend(detections.iter().map(|d| match predicted {
                Some(p) => -iou_xywh(p, d.bbox),
                None => 0.0,
            }));
        }
        let pairs = if nt > 0 && nd > 0 {
            linear_sum_assignment(&self.cost, nt, nd, false)
                .map_err(|error| TrackError::Assignment { frame, error })?
        } else {
            Vec::new()
        };

        let mut assignments: Vec<Option<Assignment>> = vec![None; nd];
        let report = |streak: u32, frames_seen: u32, min_hits: u32| {
            streak >= min_hits || frames_seen <= min_hits
        };
        for (t, d) in pairs {
            if -self.cost[t * nd + d] < self.config.min_iou {
                continue;
            }
            let m = &mut self.motion[t];
            m.filter.update(detections[d].bbox);
            m.time_since_update = 0;
            m.hit_streak = m.hit_streak.saturating_add(1);
            let track = &mut self.tracks[t];
            track.absorb(frame, None, self.prepared.position(d), &self.config.filter);
            assignments[d] = Some(Assignment {
                track_id: track.id,
                new_track: false,
                reported: report(m.hit_streak, self.frames_seen, self.config.min_hits),
            });
        }
        for (d, det) in detections.iter().enumerate() {
            if assignments[d].is_some() {
                continue;
            }
            let id = self.next_id;
            self.next_id += 1;
            self.tracks.push(Track::start(
                id,
                frame,
                None,
                self.prepared.position(d),
                &self.config.filter,
            ));
            // SORT's hit streak does not count the creating detection: a new
            // track has streak 0, so only `min_hits = 0` reports it at birth.
            self.motion.push(Motion {
                filter: BoxFilter::new(det.bbox),
                time_since_update: 0,
                hit_streak: 0,
            });
            assignments[d] = Some(Assignment {
                track_id: id,
                new_track: true,
                reported: report(0, self.frames_seen, self.config.min_hits),
            });
        }

        // Delete stale tracks, keeping the two vectors aligned.
        let max_age = self.config.max_age;
        self.keep.clear();
        self.keep
            .extend(self.motion.iter().map(|m| m.time_since_update <= max_age));
        let mut flags = self.keep.iter();
        self.tracks
            .retain(|_| *flags.next().expect("one flag per track"));
        let mut flags = self.keep.iter();
        self.motion
            .retain(|_| *flags.next().expect("one flag per track"));
        Ok(FrameAssociations { frame, assignments })
    }

    fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    fn footprint(&self) -> Footprint {
        Footprint {
            tracks: self.tracks.len(),
            scratch_elements: self.prepared.capacity()
                + self.cost.capacity()
                + self.keep.capacity(),
        }
    }
}

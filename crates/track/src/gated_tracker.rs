//! The tracking loop shared by the MOT-DETR, hybrid and 3D-position trackers.
//!
//! Per frame: validate the detections, predict every track's position filter,
//! price every (track, detection) pair with the cost model, solve the gated
//! assignment, update matched tracks, start a track for every unmatched
//! associable detection, and (only if `max_age` is set) delete tracks unseen for
//! more than `max_age` frames. Tracks are confirmed at once and, by default, never
//! deleted: in a static scene an object out of view is not gone.

use crate::association::{
    AppearanceCost, AssignmentScratch, AssociationCost, CHI2_3D_95, COSINE_GATE, CostScratch,
    HybridCost, POSITION3D_GATE, PositionCost, PositionNormalisation, gated_assignment,
};
use crate::detection::Detection;
use crate::error::{ConfigError, TrackError};
use crate::position_filter::PositionFilterParams;
use crate::prepared::PreparedFrame;
use crate::track::Track;
use crate::tracker::{Assignment, Footprint, FrameAssociations, Needs, Tracker};

/// A tracker made of a cost model and the shared loop.
#[derive(Debug, Clone)]
pub struct GatedTracker<C: AssociationCost> {
    cost_model: C,
    filter: PositionFilterParams,
    max_age: Option<u32>,
    tracks: Vec<Track>,
    next_id: u64,
    last_frame: Option<u32>,
    /// Embedding length, fixed by the first embedding seen.
    dim: Option<usize>,
    // Per-frame buffers, reused: they grow to the largest frame and then stay.
    prepared: PreparedFrame,
    associable: Vec<usize>,
    cost: Vec<f64>,
    cost_scratch: CostScratch,
    assignment_scratch: AssignmentScratch,
}

/// The paper's tracker: appearance-only association.
pub type MotDetrTracker = GatedTracker<AppearanceCost>;
/// The authors' code: position + appearance.
pub type HybridTracker = GatedTracker<HybridCost>;
/// The group's earlier tracker: 3D position only.
pub type Position3dTracker = GatedTracker<PositionCost>;

/// Settings of [`MotDetrTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotDetrConfig {
    /// Largest admissible cosine distance (paper: 0.8).
    pub cosine_gate: f64,
    /// Delete tracks unseen for more than this many frames; `None` (the paper) keeps them.
    pub max_age: Option<u32>,
    /// The map's position filter (not used for association here).
    pub filter: PositionFilterParams,
}

impl Default for MotDetrConfig {
    fn default() -> Self {
        Self {
            cosine_gate: COSINE_GATE,
            max_age: None,
            filter: PositionFilterParams::default(),
        }
    }
}

/// Settings of [`HybridTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridConfig {
    /// Weight `w` of the cosine term, in `[0, 1]`. The reference notes do not give
    /// the authors' default; 0.5 weighs the two terms equally.
    pub weight: f64,
    pub cosine_gate: f64,
    /// Largest admissible squared Mahalanobis distance (chi2(3, 0.95) = 7.8147).
    pub mahalanobis_gate: f64,
    /// Default: the authors' [`PositionNormalisation::MatrixMax`].
    pub normalisation: PositionNormalisation,
    pub max_age: Option<u32>,
    pub filter: PositionFilterParams,
}

impl Default for HybridConfig {
    fn default() -> Self {
        Self {
            weight: 0.5,
            cosine_gate: COSINE_GATE,
            mahalanobis_gate: CHI2_3D_95,
            normalisation: PositionNormalisation::MatrixMax,
            max_age: None,
            filter: PositionFilterParams::default(),
        }
    }
}

/// Settings of [`Position3dTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position3dConfig {
    /// Largest admissible squared Mahalanobis distance (the earlier paper: 7.82).
    pub mahalanobis_gate: f64,
    pub max_age: Option<u32>,
    pub filter: PositionFilterParams,
}

impl Default for Position3dConfig {
    fn default() -> Self {
        Self {
            mahalanobis_gate: POSITION3D_GATE,
            max_age: None,
            filter: PositionFilterParams::default(),
        }
    }
}

pub(crate) fn check_filter(p: &PositionFilterParams) -> Result<(), ConfigError> {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    ConfigError::check(
        "initial_variance",
        p.initial_variance,
        positive(p.initial_variance),
        "must be finite and > 0",
    )?;
    ConfigError::check(
        "measurement_variance",
        p.measurement_variance,
        positive(p.measurement_variance),
        "must be finite and > 0",
    )?;
    ConfigError::check(
        "process_variance",
        p.process_variance,
        p.process_variance.is_finite() && p.process_variance >= 0.0,
        "must be finite and >= 0",
    )
}

fn check_gate(field: &'static str, v: f64) -> Result<(), ConfigError> {
    ConfigError::check(
        field,
        v,
        v.is_finite() && v >= 0.0,
        "must be finite and >= 0",
    )
}

impl MotDetrTracker {
    pub fn new(config: MotDetrConfig) -> Result<Self, ConfigError> {
        check_gate("cosine_gate", config.cosine_gate)?;
        check_filter(&config.filter)?;
        Ok(GatedTracker::with_cost(
            AppearanceCost {
                gate: config.cosine_gate,
            },
            config.filter,
            config.max_age,
        ))
    }
}

impl HybridTracker {
    pub fn new(config: HybridConfig) -> Result<Self, ConfigError> {
        ConfigError::check(
            "weight",
            config.weight,
            (0.0..=1.0).contains(&config.weight),
            "must be in [0, 1]",
        )?;
        check_gate("cosine_gate", config.cosine_gate)?;
        check_gate("mahalanobis_gate", config.mahalanobis_gate)?;
        ConfigError::check(
            "mahalanobis_gate",
            config.mahalanobis_gate,
            config.mahalanobis_gate > 0.0,
            "must be > 0 (it scales the position term)",
        )?;
        check_filter(&config.filter)?;
        Ok(GatedTracker::with_cost(
            HybridCost {
                weight: config.weight,
                cosine_gate: config.cosine_gate,
                mahalanobis_gate: config.mahalanobis_gate,
                normalisation: config.normalisation,
            },
            config.filter,
            config.max_age,
        ))
    }
}

impl Position3dTracker {
    pub fn new(config: Position3dConfig) -> Result<Self, ConfigError> {
        check_gate("mahalanobis_gate", config.mahalanobis_gate)?;
        check_filter(&config.filter)?;
        Ok(GatedTracker::with_cost(
            PositionCost {
                gate: config.mahalanobis_gate,
            },
            config.filter,
            config.max_age,
        ))
    }
}

impl<C: AssociationCost> GatedTracker<C> {
    /// A tracker from any cost model (the constructors above check their settings;
    /// this one trusts them).
    pub fn with_cost(cost_model: C, filter: PositionFilterParams, max_age: Option<u32>) -> Self {
        Self {
            cost_model,
            filter,
            max_age,
            tracks: Vec::new(),
            next_id: 1,
            last_frame: None,
            dim: None,
            prepared: PreparedFrame::default(),
            associable: Vec::new(),
            cost: Vec::new(),
            cost_scratch: CostScratch::default(),
            assignment_scratch: AssignmentScratch::default(),
        }
    }

    pub fn cost_model(&self) -> &C {
        &self.cost_model
    }
}

/// Frame-order check shared by all trackers.
pub(crate) fn check_frame(frame: u32, last: Option<u32>) -> Result<(), TrackError> {
    if frame == 0 {
        return Err(TrackError::FrameZero);
    }
    match last {
        Some(previous) if frame <= previous => Err(TrackError::FrameOrder { frame, previous }),
        _ => Ok(()),
    }
}

impl<C: AssociationCost> Tracker for GatedTracker<C> {
    fn name(&self) -> &'static str {
        self.cost_model.name()
    }

    fn needs(&self) -> Needs {
        self.cost_model.needs()
    }

    fn step(
        &mut self,
        frame: u32,
        detections: &[Detection],
    ) -> Result<FrameAssociations, TrackError> {
        check_frame(frame, self.last_frame)?;
        let name = self.cost_model.name();
        let needs = self.cost_model.needs();
        self.prepared
            .prepare(name, frame, detections, needs, &mut self.dim)?;

        self.associable.clear();
        self.associable.extend(
            (0..detections.len()).filter(|&d| self.cost_model.associable(&self.prepared, d)),
        );
        // Predict first: position costs use the predicted covariance. Nothing below
        // can fail on validated input (every cost is finite by construction; the
        // solver's error is kept for the contract's sake).
        for t in &mut self.tracks {
            t.predict(&self.filter);
        }
        let (nt, nd) = (self.tracks.len(), self.associable.len());
        let pairs = if nt > 0 && nd > 0 {
            self.cost.clear();
            self.cost.resize(nt * nd, 0.0);
            self.cost_model.fill(
                &self.tracks,
                &self.prepared,
                &self.associable,
                &self.filter,
                &mut self.cost_scratch,
                &mut self.cost,
            );
            gated_assignment(&self.cost, nt, nd, &mut self.assignment_scratch)
                .map_err(|error| TrackError::Assignment { frame, error })?
        } else {
            Vec::new()
        };
        self.last_frame = Some(frame);

        let mut assignments: Vec<Option<Assignment>> = vec![None; detections.len()];
        for &(t, j) in &pairs {
            let d = self.associable[j];
            let track = &mut self.tracks[t];
            track.absorb(
                frame,
                self.prepared.embedding(d),
                self.prepared.position(d),
                &self.filter,
            );
            assignments[d] = Some(Assignment {
                track_id: track.id,
                new_track: false,
                reported: true,
            });
        }
        for &d in &self.associable {
            if assignments[d].is_none() {
                let id = self.next_id;
                self.next_id += 1;
                self.tracks.push(Track::start(
                    id,
                    frame,
                    self.prepared.embedding(d),
                    self.prepared.position(d),
                    &self.filter,
                ));
                assignments[d] = Some(Assignment {
                    track_id: id,
                    new_track: true,
                    reported: true,
                });
            }
        }
        if let Some(max_age) = self.max_age {
            self.tracks.retain(|t| frame - t.last_frame <= max_age);
        }
        Ok(FrameAssociations { frame, assignments })
    }

    fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    fn footprint(&self) -> Footprint {
        Footprint {
            tracks: self.tracks.len(),
            scratch_elements: self.prepared.capacity()
                + self.associable.capacity()
                + self.cost.capacity()
                + self.cost_scratch.capacity()
                + self.assignment_scratch.capacity(),
        }
    }
}

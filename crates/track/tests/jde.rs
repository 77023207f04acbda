//! FairMOT's JDE tracker: the track state machine, the three association stages,
//! the motion gate, duplicate removal, thresholds, bad input, bad settings and
//! bounded memory.

use motdetr_geometry::{BoxXywh, iou_xywh};
use motdetr_track::nalgebra::Vector3;
use motdetr_track::{
    Detection, JdeConfig, JdeMotion, JdeStage, JdeTrackState, JdeTracker, TrackError, Tracker,
    TrackerKind, TrackerOptions,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DIM: usize = 16;

/// An embedding pointing along axis `k` of 16 (not normalised: the tracker does it).
fn axis(k: usize) -> Vec<f32> {
    let mut e = vec![0.0f32; DIM];
    e[k] = 2.0;
    e
}

/// A 30 x 30 px detection at `(x, y)` with identity `k`, score 0.9.
fn det(k: usize, x: f64, y: f64) -> Detection {
    Detection::boxed(BoxXywh::new(x, y, 30.0, 30.0), 0.9).with_embedding(axis(k))
}

fn jde() -> JdeTracker {
    JdeTracker::new(JdeConfig::default()).unwrap()
}

fn id_of(r: &motdetr_track::FrameAssociations, d: usize) -> u64 {
    r.assignments[d].expect("detection placed").track_id
}

#[test]
fn defaults_are_fairmots_published_values() {
    let c = JdeConfig::default();
    assert_eq!(
        (
            c.conf_thres,
            c.det_thresh,
            c.motion_lambda,
            c.gating_threshold
        ),
        (0.4, 0.4, 0.98, 9.4877)
    );
    assert_eq!(
        (
            c.embedding_thresh,
            c.iou_thresh,
            c.unconfirmed_iou_thresh,
            c.duplicate_iou_distance
        ),
        (0.4, 0.5, 0.7, 0.15)
    );
    assert_eq!((c.max_time_lost, c.feature_alpha), (30, 0.9));
    assert!(!c.activate_at_birth);
    assert_eq!(c.motion, JdeMotion::Fused);
    let t = jde();
    assert_eq!(t.name(), "jde");
    assert_eq!(TrackerKind::parse("jde"), Some(TrackerKind::Jde));
    assert_eq!(TrackerKind::Jde.build_default().name(), "jde");
}

#[test]
fn first_frame_tracks_are_active_later_ones_wait_for_a_second_detection() {
    let mut t = jde();
    let r = t.step(1, &[det(0, 100.0, 100.0)]).unwrap();
    let a = r.assignments[0].unwrap();
    assert!(
        a.new_track && a.reported,
        "FairMOT activates at frame_id == 1"
    );
    assert_eq!(t.state(1), Some(JdeTrackState::Tracked));

    // A second object appears: a new, unconfirmed, unreported track.
    let r = t
        .step(2, &[det(0, 100.0, 100.0), det(1, 400.0, 100.0)])
        .unwrap();
    assert_eq!(
        t.last_stages(),
        &[Some(JdeStage::Embedding), Some(JdeStage::New)]
    );
    let b = r.assignments[1].unwrap();
    assert!(b.new_track && !b.reported);
    assert_eq!(t.state(b.track_id), Some(JdeTrackState::Unconfirmed));
    assert_eq!(r.mot_rows(&[det(0, 100.0, 100.0)]).len(), 1);

    // Seen again: matched in the unconfirmed stage (unconfirmed tracks are not in
    // the embedding stage's pool), now tracked and reported.
    let r = t
        .step(3, &[det(0, 100.0, 100.0), det(1, 403.0, 100.0)])
        .unwrap();
    assert_eq!(
        t.last_stages(),
        &[Some(JdeStage::Embedding), Some(JdeStage::Unconfirmed)]
    );
    assert_eq!(id_of(&r, 1), b.track_id);
    assert!(r.assignments[1].unwrap().reported);
    assert_eq!(t.state(b.track_id), Some(JdeTrackState::Tracked));
}

#[test]
fn activate_at_birth_reports_new_tracks_at_once_and_keeps_them_as_lost() {
    let mut t = JdeTracker::new(JdeConfig {
        activate_at_birth: true,
        ..JdeConfig::default()
    })
    .unwrap();
    t.step(1, &[det(0, 100.0, 100.0)]).unwrap();
    let r = t
        .step(2, &[det(0, 100.0, 100.0), det(1, 400.0, 100.0)])
        .unwrap();
    let b = r.assignments[1].unwrap();
    assert!(b.new_track && b.reported);
    assert_eq!(t.state(b.track_id), Some(JdeTrackState::Tracked));
    t.step(3, &[det(0, 100.0, 100.0)]).unwrap();
    assert_eq!(t.state(b.track_id), Some(JdeTrackState::Lost));
    let r = t.step(4, &[det(1, 400.0, 100.0)]).unwrap();
    assert_eq!(id_of(&r, 0), b.track_id);
    assert_eq!(t.last_stages(), &[Some(JdeStage::Embedding)]);
}

#[test]
fn an_unconfirmed_track_unmatched_in_its_second_frame_is_removed() {
    let mut t = jde();
    t.step(1, &[det(0, 100.0, 100.0)]).unwrap();
    let r = t
        .step(2, &[det(0, 100.0, 100.0), det(1, 400.0, 100.0)])
        .unwrap();
    let young = id_of(&r, 1);
    t.step(3, &[det(0, 100.0, 100.0)]).unwrap();
    assert_eq!(t.state(young), None, "removed, not lost");
    assert_eq!(t.tracks().len(), 1);

    // An unconfirmed track whose object jumps: removed, the jump starts a new one.
    let r = t
        .step(4, &[det(0, 100.0, 100.0), det(2, 400.0, 300.0)])
        .unwrap();
    let other = id_of(&r, 1);
    let r = t
        .step(5, &[det(0, 100.0, 100.0), det(2, 700.0, 300.0)])
        .unwrap();
    assert_eq!(t.state(other), None);
    assert_ne!(id_of(&r, 1), other);
    assert_eq!(t.last_stages()[1], Some(JdeStage::New));
}

#[test]
fn tracked_becomes_lost_after_a_miss_and_is_refound_by_embedding_after_a_jump() {
    let mut t = jde();
    for frame in 1..=5 {
        t.step(frame, &[det(0, 100.0, 100.0)]).unwrap();
    }
    let r = t.step(6, &[]).unwrap();
    assert!(r.assignments.is_empty());
    assert_eq!(t.state(1), Some(JdeTrackState::Lost));
    for frame in 7..=29 {
        t.step(frame, &[]).unwrap();
        assert_eq!(t.state(1), Some(JdeTrackState::Lost));
    }
    // The camera moved: the box is 40 px off, no overlap with the last one, but
    // the lost track's covariance has grown for 24 frames, so the motion gate
    // admits it and the embedding decides.
    let jumped = det(0, 140.0, 100.0);
    assert_eq!(iou_xywh(jumped.bbox, t.filtered_box(1).unwrap()), 0.0);
    let r = t.step(30, std::slice::from_ref(&jumped)).unwrap();
    assert_eq!(t.last_stages(), &[Some(JdeStage::Embedding)]);
    let a = r.assignments[0].unwrap();
    assert_eq!((a.track_id, a.new_track, a.reported), (1, false, true));
    assert_eq!(t.state(1), Some(JdeTrackState::Tracked));
    assert_eq!(t.tracks()[0].hits, 6);
}

#[test]
fn a_lost_track_is_removed_after_max_time_lost_frames() {
    let mut t = jde();
    t.step(1, &[det(0, 100.0, 100.0)]).unwrap();
    // Last seen at frame 1; frame - last <= 30 keeps it.
    for frame in 2..=31 {
        t.step(frame, &[]).unwrap();
    }
    assert_eq!(t.state(1), Some(JdeTrackState::Lost));
    // Frame 32: 31 > 30 frames unseen, removed (after the frame's association,
    // which could still have re-found it).
    t.step(32, &[]).unwrap();
    assert_eq!(t.state(1), None);
    assert!(t.tracks().is_empty());
    let r = t.step(33, &[det(0, 100.0, 100.0)]).unwrap();
    assert_ne!(
        id_of(&r, 0),
        1,
        "a removed track's object comes back with a new id"
    );

    // Re-found in the last frame it may be.
    let mut t = jde();
    t.step(1, &[det(0, 100.0, 100.0)]).unwrap();
    for frame in 2..=31 {
        t.step(frame, &[]).unwrap();
    }
    let r = t.step(32, &[det(0, 100.0, 100.0)]).unwrap();
    assert_eq!(id_of(&r, 0), 1);
}

#[test]
fn a_changed_embedding_falls_back_to_iou() {
    let mut t = jde();
    t.step(1, &[det(0, 100.0, 100.0)]).unwrap();
    t.step(2, &[det(0, 100.0, 100.0)]).unwrap();
    // Orthogonal embedding: fused cost 0.98 > 0.4, but the box overlaps.
    let r = t.step(3, &[det(5, 104.0, 101.0)]).unwrap();
    assert_eq!(t.last_stages(), &[Some(JdeStage::Iou)]);
    assert_eq!(id_of(&r, 0), 1);
    // The smoothed embedding moved 10 % towards the new one (alpha 0.9).
    let e = t.tracks()[0].embedding.as_ref().unwrap().unit();
    let expected = 0.1 / (0.9f32 * 0.9 + 0.1 * 0.1).sqrt();
    assert!((e[5] - expected).abs() < 1e-6, "{e:?}");
}

#[test]
fn the_same_embedding_far_away_is_gated_by_the_motion_model() {
    let mut t = jde();
    for frame in 1..=3 {
        t.step(frame, &[det(0, 100.0, 100.0)]).unwrap();
    }
    let r = t.step(4, &[det(0, 600.0, 100.0)]).unwrap();
    assert_eq!(t.last_stages(), &[Some(JdeStage::New)]);
    assert_ne!(id_of(&r, 0), 1);
    assert_eq!(t.state(1), Some(JdeTrackState::Lost));
    assert!(!r.assignments[0].unwrap().reported);
}

/// Views far apart: the box jumps by more than its size, which the published gate
/// forbids; appearance only matches it by embedding, and a different embedding at the
/// same place still starts a track of its own.
#[test]
fn appearance_only_matches_a_jump_the_motion_gate_forbids() {
    let mut t = JdeTracker::new(JdeConfig {
        motion: JdeMotion::AppearanceOnly,
        ..JdeConfig::default()
    })
    .unwrap();
    for frame in 1..=3 {
        t.step(frame, &[det(0, 100.0, 100.0)]).unwrap();
    }
    let r = t
        .step(4, &[det(0, 600.0, 100.0), det(1, 100.0, 100.0)])
        .unwrap();
    assert_eq!(id_of(&r, 0), 1, "re-found by embedding across the jump");
    assert_eq!(
        t.last_stages(),
        &[Some(JdeStage::Embedding), Some(JdeStage::New)]
    );
    assert_eq!(t.state(1), Some(JdeTrackState::Tracked));
    // The same frames with the published gate: the jump starts a new track, and the
    // other identity at the old place takes track 1 by IoU (its embedding is too far).
    let mut t = jde();
    for frame in 1..=3 {
        t.step(frame, &[det(0, 100.0, 100.0)]).unwrap();
    }
    let r = t
        .step(4, &[det(0, 600.0, 100.0), det(1, 100.0, 100.0)])
        .unwrap();
    assert_eq!(t.last_stages(), &[Some(JdeStage::New), Some(JdeStage::Iou)]);
    assert_eq!(id_of(&r, 1), 1);
}

/// `TrackerKind::build` passes the two JDE options on (the command lines' flags).
#[test]
fn tracker_options_choose_the_jde_rules() {
    let frames = |options: &TrackerOptions| {
        let mut t = TrackerKind::Jde.build(options).unwrap();
        t.step(1, &[det(0, 100.0, 100.0)]).unwrap();
        let second = t
            .step(2, &[det(0, 600.0, 100.0), det(1, 300.0, 300.0)])
            .unwrap();
        (
            second.assignments[0].unwrap().track_id,
            second.assignments[1].unwrap().reported,
        )
    };
    assert_eq!(frames(&TrackerOptions::default()), (2, false));
    let lifted = TrackerOptions {
        jde_activate_at_birth: Some(true),
        jde_motion: Some(JdeMotion::AppearanceOnly),
        ..TrackerOptions::default()
    };
    assert_eq!(frames(&lifted), (1, true));
    assert_eq!(JdeMotion::default(), JdeConfig::default().motion);
    assert_eq!(JdeMotion::AppearanceOnly.name(), "appearance_only");
}

#[test]
fn the_embedding_stage_prefers_appearance_over_overlap() {
    // Two overlapping objects swap places between frames (within the gate): the
    // embedding stage follows identity, where IoU alone would keep positions.
    let mut t = jde();
    for frame in 1..=3 {
        t.step(frame, &[det(0, 100.0, 100.0), det(1, 105.0, 100.0)])
            .unwrap();
    }
    let r = t
        .step(4, &[det(1, 100.0, 100.0), det(0, 105.0, 100.0)])
        .unwrap();
    assert_eq!(
        t.last_stages(),
        &[Some(JdeStage::Embedding), Some(JdeStage::Embedding)]
    );
    assert_eq!((id_of(&r, 0), id_of(&r, 1)), (2, 1));
}

#[test]
fn a_new_track_on_an_older_lost_one_is_removed_as_a_duplicate() {
    let mut t = jde();
    for frame in 1..=3 {
        t.step(frame, &[det(0, 100.0, 100.0)]).unwrap();
    }
    t.step(4, &[]).unwrap();
    // Same place, other embedding: the lost track is not re-found (cost 0.98) and
    // the IoU stage only sees tracked tracks, so a new track starts on top of the
    // lost one; the lost one is older (2 frames against 0), the new one goes.
    let r = t.step(5, &[det(3, 100.0, 100.0)]).unwrap();
    assert_eq!(r.assignments, vec![None]);
    assert_eq!(t.last_stages(), &[None]);
    assert_eq!(t.tracks().len(), 1);
    assert_eq!(t.state(1), Some(JdeTrackState::Lost));
}

#[test]
fn a_lost_track_under_an_older_tracked_one_is_removed_as_a_duplicate() {
    let mut t = jde();
    // Object 0 moves right 5 px a frame towards object 1, which is seen twice and
    // then lost at x = 100.
    let a = |frame: u32| det(0, 5.0 * (frame - 1) as f64, 100.0);
    t.step(1, &[a(1), det(1, 100.0, 100.0)]).unwrap();
    t.step(2, &[a(2), det(1, 100.0, 100.0)]).unwrap();
    for frame in 3..=20 {
        let r = t.step(frame, &[a(frame)]).unwrap();
        assert_eq!(id_of(&r, 0), 1, "frame {frame}");
        assert_eq!(t.state(2), Some(JdeTrackState::Lost), "frame {frame}");
    }
    // Frame 21: object 0's box covers the lost one; track 1 (20 frames) is older
    // than track 2 (1 frame), so the lost track goes.
    let r = t.step(21, &[a(21)]).unwrap();
    assert_eq!(id_of(&r, 0), 1);
    assert_eq!(t.state(2), None);
    assert_eq!(t.tracks().len(), 1);
}

#[test]
fn empty_frames_and_a_first_detection_after_them() {
    let mut t = jde();
    for frame in 1..=3 {
        let r = t.step(frame, &[]).unwrap();
        assert!(r.assignments.is_empty() && r.mot_rows(&[]).is_empty());
    }
    assert!(t.tracks().is_empty());
    // Only the tracker's first step activates tracks at birth.
    let r = t.step(4, &[det(0, 100.0, 100.0)]).unwrap();
    assert!(!r.assignments[0].unwrap().reported);
    let r = t.step(5, &[det(0, 100.0, 100.0)]).unwrap();
    assert!(r.assignments[0].unwrap().reported);
}

#[test]
fn detections_under_the_thresholds_start_no_track() {
    let mut t = jde();
    let weak = Detection::boxed(BoxXywh::new(0.0, 0.0, 30.0, 30.0), 0.3).with_embedding(axis(0));
    // conf_thres is exclusive: a score of exactly 0.4 is dropped too.
    let edge = Detection::boxed(BoxXywh::new(200.0, 0.0, 30.0, 30.0), 0.4).with_embedding(axis(1));
    let r = t.step(1, &[weak, edge]).unwrap();
    assert_eq!(r.assignments, vec![None, None]);
    assert_eq!(r.dropped(), 2);
    assert!(t.tracks().is_empty());

    // det_thresh above conf_thres: a middling detection continues a track but
    // does not start one.
    let mut t = JdeTracker::new(JdeConfig {
        det_thresh: 0.6,
        ..JdeConfig::default()
    })
    .unwrap();
    let mid = |k: usize, x: f64| {
        Detection::boxed(BoxXywh::new(x, 0.0, 30.0, 30.0), 0.5).with_embedding(axis(k))
    };
    t.step(1, &[det(0, 0.0, 0.0)]).unwrap();
    let r = t.step(2, &[mid(0, 2.0), mid(1, 300.0)]).unwrap();
    assert_eq!(id_of(&r, 0), 1);
    assert_eq!(r.assignments[1], None);
    assert_eq!(t.tracks().len(), 1);
}

#[test]
fn invalid_input_is_refused_and_changes_nothing() {
    let mut t = jde();
    t.step(1, &[det(0, 100.0, 100.0)]).unwrap();
    let before = t.tracks().to_vec();

    let mut nan_score = det(0, 100.0, 100.0);
    nan_score.score = f64::NAN;
    assert!(matches!(
        t.step(2, &[nan_score]),
        Err(TrackError::InvalidScore {
            frame: 2,
            index: 0,
            ..
        })
    ));
    let nan_box = det(0, f64::NAN, 100.0);
    let e = t.step(2, &[det(1, 0.0, 0.0), nan_box]).unwrap_err();
    assert!(matches!(e, TrackError::InvalidBox { index: 1, .. }), "{e}");
    let mut nan_embedding = det(0, 100.0, 100.0);
    nan_embedding.embedding.as_mut().unwrap()[3] = f32::NAN;
    let e = t.step(2, &[nan_embedding]).unwrap_err();
    assert!(
        matches!(e, TrackError::NonFiniteEmbedding { entry: 3, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("finite"), "{e}");
    // Even a detection under conf_thres is validated: bad data is a wiring error.
    let mut weak_nan = det(0, 100.0, 100.0);
    weak_nan.score = 0.1;
    weak_nan.embedding = Some(vec![f32::INFINITY; DIM]);
    assert!(t.step(2, &[weak_nan]).is_err());
    let missing = Detection::boxed(BoxXywh::new(0.0, 0.0, 30.0, 30.0), 0.9);
    assert!(matches!(
        t.step(2, &[missing]),
        Err(TrackError::MissingEmbedding { tracker: "jde", .. })
    ));
    assert!(matches!(
        t.step(1, &[]),
        Err(TrackError::FrameOrder {
            frame: 1,
            previous: 1
        })
    ));

    assert_eq!(t.tracks(), &before[..], "refused steps change nothing");
    assert_eq!(t.state(1), Some(JdeTrackState::Tracked));
    let r = t.step(2, &[det(0, 100.0, 100.0)]).unwrap();
    assert_eq!(id_of(&r, 0), 1);
}

#[test]
fn settings_out_of_range_are_refused() {
    let bad = |c: JdeConfig| JdeTracker::new(c).unwrap_err();
    let d = JdeConfig::default();
    let cases = [
        (
            JdeConfig {
                motion_lambda: 1.5,
                ..d
            },
            "motion_lambda",
        ),
        (
            JdeConfig {
                conf_thres: f64::NAN,
                ..d
            },
            "conf_thres",
        ),
        (
            JdeConfig {
                det_thresh: f64::INFINITY,
                ..d
            },
            "det_thresh",
        ),
        (
            JdeConfig {
                gating_threshold: -1.0,
                ..d
            },
            "gating_threshold",
        ),
        (
            JdeConfig {
                embedding_thresh: f64::NAN,
                ..d
            },
            "embedding_thresh",
        ),
        (
            JdeConfig {
                iou_thresh: 1.2,
                ..d
            },
            "iou_thresh",
        ),
        (
            JdeConfig {
                unconfirmed_iou_thresh: -0.1,
                ..d
            },
            "unconfirmed_iou_thresh",
        ),
        (
            JdeConfig {
                duplicate_iou_distance: 2.0,
                ..d
            },
            "duplicate_iou_distance",
        ),
        (
            JdeConfig {
                feature_alpha: 1.1,
                ..d
            },
            "feature_alpha",
        ),
    ];
    for (config, field) in cases {
        let e = bad(config);
        assert_eq!(e.field, field);
        assert!(e.to_string().contains(field), "{e}");
    }
    let mut c = d;
    c.filter.measurement_variance = 0.0;
    assert_eq!(bad(c).field, "measurement_variance");
}

#[test]
fn tracks_keep_the_3d_map() {
    let mut t = jde();
    let located = |x: f64, z: f64| det(0, x, 100.0).with_position(Vector3::new(0.1, 0.2, z));
    t.step(1, &[located(100.0, 1.0)]).unwrap();
    t.step(2, &[det(0, 101.0, 100.0)]).unwrap(); // no 3D point this time
    t.step(3, &[located(102.0, 1.02)]).unwrap();
    let map = t.map();
    assert_eq!(map.tracker, "jde");
    assert_eq!(map.objects.len(), 1);
    let o = &map.objects[0];
    assert_eq!(o.hits, 3);
    let p = o.position.unwrap();
    assert!(p[2] > 1.0 && p[2] < 1.02, "{p:?}");
}

/// 20,000 frames of 10 objects seen now and then (the camera sometimes jumps
/// far, so tracks get lost and removed) plus random false positives: the live
/// tracks stay within what `max_time_lost` allows and the buffers within what
/// the largest frame needs.
#[test]
fn memory_stays_bounded_over_a_long_sequence() {
    const OBJECTS: usize = 10;
    const FALSE_POSITIVES: usize = 3;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut t = jde();
    let frames = 20_000u32;
    let (mut offset_x, mut offset_y) = (0.0, 0.0);
    let mut detections = Vec::new();
    let mut max_tracks = 0;
    let mut max_scratch = 0;
    for frame in 1..=frames {
        if rng.random_range(0..50) == 0 {
            offset_x = rng.random_range(-300.0..300.0);
            offset_y = rng.random_range(-200.0..200.0);
        }
        detections.clear();
        for k in 0..OBJECTS {
            if rng.random_range(0..4) > 0 {
                let x = 400.0 + offset_x + 60.0 * (k % 5) as f64;
                let y = 300.0 + offset_y + 60.0 * (k / 5) as f64;
                detections.push(det(k, x, y));
            }
        }
        for _ in 0..rng.random_range(0..=FALSE_POSITIVES) {
            let e: Vec<f32> = (0..DIM).map(|_| rng.random_range(-1.0..1.0)).collect();
            detections.push(
                Detection::boxed(
                    BoxXywh::new(
                        rng.random_range(0.0..1200.0),
                        rng.random_range(0.0..800.0),
                        30.0,
                        30.0,
                    ),
                    rng.random_range(0.0..1.0),
                )
                .with_embedding(e),
            );
        }
        t.step(frame, &detections).unwrap();
        let f = t.footprint();
        max_tracks = max_tracks.max(f.tracks);
        // Each frame starts at most OBJECTS + FALSE_POSITIVES tracks; none lives
        // unmatched for more than max_time_lost + 1 frames.
        assert!(
            f.tracks <= (30 + 2) * (OBJECTS + FALSE_POSITIVES),
            "{} tracks at frame {frame}",
            f.tracks
        );
        max_scratch = max_scratch.max(f.scratch_elements);
    }
    // The buffers are sized by one frame: cost and solver matrices (tracks x
    // detections), per-track and per-detection flags and the prepared embeddings,
    // each at most twice its length (Vec growth). Tracks during a step: the
    // live ones plus that frame's new ones.
    let (n, tracks) = (
        OBJECTS + FALSE_POSITIVES,
        max_tracks + OBJECTS + FALSE_POSITIVES,
    );
    let bound = 2 * (2 * tracks * n + 4 * tracks + n * (DIM + 5));
    assert!(
        max_scratch <= bound,
        "buffers reached {max_scratch} elements, more than one frame needs ({bound})"
    );
    assert!(max_tracks >= OBJECTS, "{max_tracks}");
}

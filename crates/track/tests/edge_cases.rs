//! Edge cases: empty frames, missing or invalid fields, frame order, deletion,
//! SORT's counters, configuration and file-line errors.

use motdetr_geometry::BoxXywh;
use motdetr_track::nalgebra::Vector3;
use motdetr_track::{
    Detection, DetectionSequence, HybridConfig, HybridTracker, MotDetrConfig, MotDetrTracker,
    Position3dConfig, Position3dTracker, SequenceError, SortConfig, SortTracker, TrackError,
    Tracker, TrackerKind, TrackerOptions, run_sequence,
};
use std::path::Path;

/// A unit-ish embedding pointing along axis `k` of 8.
fn axis(k: usize) -> Vec<f32> {
    let mut e = vec![0.01f32; 8];
    e[k] = 1.0;
    e
}

fn det(k: usize, x: f64) -> Detection {
    Detection::boxed(BoxXywh::new(x, 10.0, 20.0, 20.0), 0.8)
        .with_embedding(axis(k))
        .with_position(Vector3::new(k as f64, 0.0, 1.0))
}

fn motdetr() -> MotDetrTracker {
    MotDetrTracker::new(MotDetrConfig::default()).unwrap()
}

#[test]
fn empty_frames_keep_tracks_and_inflate_the_position_covariance() {
    let mut t = motdetr();
    let a = t.step(1, &[det(0, 0.0), det(1, 50.0)]).unwrap();
    assert_eq!(
        a.assignments
            .iter()
            .filter(|x| x.unwrap().new_track)
            .count(),
        2
    );
    for frame in 2..=10 {
        let r = t.step(frame, &[]).unwrap();
        assert!(r.assignments.is_empty() && r.mot_rows(&[]).is_empty());
    }
    assert_eq!(t.tracks().len(), 2);
    // Nine predicts after P0 = 0.01: P = 0.01 + 9 * 0.001.
    let p = t.tracks()[0].position.unwrap().covariance;
    assert!((p[(0, 0)] - 0.019).abs() < 1e-12, "{p}");
    // The first object comes back and keeps its id.
    let r = t.step(11, &[det(0, 300.0)]).unwrap();
    assert_eq!(r.assignments[0].unwrap().track_id, 1);
    assert!(!r.assignments[0].unwrap().new_track);
    let rows = r.mot_rows(&[det(0, 300.0)]);
    assert_eq!(rows[0].to_line(), "11,1,300,10,20,20,0.8,-1,-1,-1");
}

#[test]
fn frames_must_start_at_one_and_increase() {
    let mut t = motdetr();
    assert_eq!(t.step(0, &[]), Err(TrackError::FrameZero));
    t.step(3, &[det(0, 0.0)]).unwrap();
    assert_eq!(
        t.step(3, &[]),
        Err(TrackError::FrameOrder {
            frame: 3,
            previous: 3
        })
    );
    assert!(t.step(2, &[]).is_err());
    assert_eq!(t.tracks().len(), 1);
    t.step(5, &[]).unwrap();
}

#[test]
fn nan_embedding_is_an_error_and_changes_nothing() {
    let mut t = motdetr();
    t.step(1, &[det(0, 0.0)]).unwrap();
    let before = t.tracks().to_vec();
    let mut bad = det(1, 40.0);
    bad.embedding.as_mut().unwrap()[3] = f32::NAN;
    match t.step(2, &[det(0, 0.0), bad]) {
        Err(TrackError::NonFiniteEmbedding {
            frame: 2,
            index: 1,
            entry: 3,
            value,
        }) => assert!(value.is_nan()),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        t.tracks(),
        &before[..],
        "a refused frame leaves the tracker as it was"
    );
    // The frame was not consumed: it can be given again, corrected.
    t.step(2, &[det(0, 0.0), det(1, 40.0)]).unwrap();
    assert_eq!(t.tracks().len(), 2);

    let mut zero = det(2, 0.0);
    zero.embedding = Some(vec![0.0; 8]);
    assert_eq!(
        t.step(3, &[zero]),
        Err(TrackError::ZeroEmbedding { frame: 3, index: 0 })
    );
    let mut inf = det(2, 0.0);
    inf.embedding.as_mut().unwrap()[0] = f32::INFINITY;
    assert!(matches!(
        t.step(3, &[inf]),
        Err(TrackError::NonFiniteEmbedding { entry: 0, .. })
    ));
}

#[test]
fn missing_and_mismatched_embeddings() {
    let no_embedding = Detection::boxed(BoxXywh::new(0.0, 0.0, 5.0, 5.0), 0.5);
    for kind in [TrackerKind::MotDetr, TrackerKind::Hybrid] {
        let mut t = kind.build_default();
        assert!(matches!(
            t.step(1, &[det(0, 0.0), no_embedding.clone()]),
            Err(TrackError::MissingEmbedding { index: 1, .. })
        ));
    }
    // SORT ignores embeddings entirely (a NaN one included).
    let mut sort = TrackerKind::Sort.build_default();
    let mut nan = no_embedding.clone();
    nan.embedding = Some(vec![f32::NAN]);
    sort.step(1, &[no_embedding.clone(), nan]).unwrap();

    let mut t = motdetr();
    t.step(1, &[det(0, 0.0)]).unwrap();
    let short =
        Detection::boxed(BoxXywh::new(0.0, 0.0, 5.0, 5.0), 0.5).with_embedding(vec![1.0; 4]);
    assert_eq!(
        t.step(2, &[short]),
        Err(TrackError::EmbeddingLength {
            frame: 2,
            index: 0,
            got: 4,
            expected: 8
        })
    );
}

#[test]
fn invalid_boxes_scores_and_positions_are_errors() {
    for kind in TrackerKind::ALL {
        let mut t = kind.build_default();
        let mut b = det(0, 0.0);
        b.bbox.w = 0.0;
        assert!(
            matches!(
                t.step(1, &[b]),
                Err(TrackError::InvalidBox { index: 0, .. })
            ),
            "{kind:?}"
        );
        let mut b = det(0, 0.0);
        b.bbox.x = f64::NAN;
        assert!(
            matches!(t.step(1, &[b]), Err(TrackError::InvalidBox { .. })),
            "{kind:?}"
        );
        let mut s = det(0, 0.0);
        s.score = f64::NAN;
        assert!(
            matches!(t.step(1, &[s]), Err(TrackError::InvalidScore { .. })),
            "{kind:?}"
        );
        let p = det(0, 0.0).with_position(Vector3::new(0.0, f64::INFINITY, 0.0));
        assert!(
            matches!(
                t.step(1, &[p]),
                Err(TrackError::NonFinitePosition { index: 0, .. })
            ),
            "{kind:?}"
        );
        assert!(t.tracks().is_empty());
    }
}

#[test]
fn position3d_drops_detections_without_a_3d_point() {
    let mut t = Position3dTracker::new(Position3dConfig::default()).unwrap();
    let mut no_point = det(1, 60.0);
    no_point.position = None;
    let r = t.step(1, &[det(0, 0.0), no_point.clone()]).unwrap();
    assert!(r.assignments[0].unwrap().new_track);
    assert_eq!(
        r.assignments[1], None,
        "no 3D point: not associated, no track"
    );
    assert_eq!(r.dropped(), 1);
    assert_eq!(r.mot_rows(&[det(0, 0.0), no_point.clone()]).len(), 1);
    let r = t.step(2, &[no_point, det(0, 0.0)]).unwrap();
    assert_eq!(r.assignments[0], None);
    assert_eq!(r.assignments[1].unwrap().track_id, 1);
    assert_eq!(t.tracks().len(), 1);
    // Embeddings are not needed.
    let bare = Detection::boxed(BoxXywh::new(0.0, 0.0, 5.0, 5.0), 0.5)
        .with_position(Vector3::new(5.0, 5.0, 5.0));
    assert!(
        t.step(3, &[bare]).unwrap().assignments[0]
            .unwrap()
            .new_track
    );
}

#[test]
fn hybrid_associates_a_detection_without_3d_point_by_appearance() {
    let mut t = HybridTracker::new(HybridConfig::default()).unwrap();
    t.step(1, &[det(0, 0.0)]).unwrap();
    let mut a_no_point = det(0, 5.0);
    a_no_point.position = None;
    let mut c_no_point = det(2, 90.0);
    c_no_point.position = None;
    let r = t.step(2, &[a_no_point, c_no_point]).unwrap();
    assert_eq!(
        r.assignments[0].unwrap().track_id,
        1,
        "matched by appearance"
    );
    let c = r.assignments[1].unwrap();
    assert!(c.new_track);
    assert!(t.tracks()[1].position.is_none(), "no 3D point yet");
    // Its first 3D point starts the filter.
    let r = t.step(3, &[det(2, 90.0)]).unwrap();
    assert_eq!(r.assignments[0].unwrap().track_id, c.track_id);
    let kf = t.tracks()[1].position.unwrap();
    assert_eq!(kf.mean, Vector3::new(2.0, 0.0, 1.0));
    let map = t.map();
    assert_eq!(map.objects[1].position, Some([2.0, 0.0, 1.0]));
    assert_eq!(
        (
            map.objects[1].first_frame,
            map.objects[1].last_frame,
            map.objects[1].hits
        ),
        (2, 3, 2)
    );
}

#[test]
fn hybrid_position_gate_refuses_a_look_alike_far_away() {
    let mut t = HybridTracker::new(HybridConfig::default()).unwrap();
    t.step(1, &[det(0, 0.0)]).unwrap();
    // Same appearance, 2 m away: outside chi2 gate (S = 0.021 I -> d^2 = 190).
    let far = det(0, 0.0).with_position(Vector3::new(2.0, 0.0, 1.0));
    let r = t.step(2, std::slice::from_ref(&far)).unwrap();
    assert!(r.assignments[0].unwrap().new_track);
    // MOT-DETR (appearance only) does match it.
    let mut m = motdetr();
    m.step(1, &[det(0, 0.0)]).unwrap();
    assert_eq!(
        m.step(2, &[far]).unwrap().assignments[0].unwrap().track_id,
        1
    );
}

#[test]
fn cosine_gate_starts_new_tracks_for_new_appearances() {
    let mut t = motdetr();
    t.step(1, &[det(0, 0.0)]).unwrap();
    let r = t.step(2, &[det(1, 0.0)]).unwrap();
    assert!(
        r.assignments[0].unwrap().new_track,
        "orthogonal embedding: distance ~1 > 0.8"
    );
    assert_eq!(t.tracks().len(), 2);
}

#[test]
fn max_age_deletes_stale_tracks_only_when_asked() {
    let mut t = MotDetrTracker::new(MotDetrConfig {
        max_age: Some(2),
        ..MotDetrConfig::default()
    })
    .unwrap();
    t.step(1, &[det(0, 0.0), det(1, 50.0)]).unwrap();
    t.step(2, &[det(1, 50.0)]).unwrap();
    t.step(3, &[det(1, 50.0)]).unwrap();
    assert_eq!(t.tracks().len(), 2, "unseen for 2 frames: kept");
    t.step(4, &[det(1, 50.0)]).unwrap();
    assert_eq!(t.tracks().len(), 1, "unseen for 3 > 2 frames: deleted");
    let r = t.step(5, &[det(0, 0.0)]).unwrap();
    assert_eq!(
        r.assignments[0].unwrap().track_id,
        3,
        "a deleted object comes back with a new id"
    );
}

#[test]
fn sort_keeps_a_still_box_and_follows_a_moving_one() {
    let mut t = SortTracker::new(SortConfig::default()).unwrap();
    for frame in 1..=20 {
        let moving = Detection::boxed(
            BoxXywh::new(100.0 + 4.0 * frame as f64, 0.0, 30.0, 30.0),
            0.9,
        );
        let still = Detection::boxed(BoxXywh::new(10.0, 200.0, 30.0, 30.0), 0.9);
        let r = t.step(frame, &[still, moving]).unwrap();
        assert_eq!(r.assignments[0].unwrap().track_id, 1);
        assert_eq!(r.assignments[1].unwrap().track_id, 2);
        assert!(r.assignments.iter().all(|a| a.unwrap().reported));
    }
    // A jump far away: IoU 0 -> new track; the old one ages out after max_age = 3.
    let jump = Detection::boxed(BoxXywh::new(700.0, 400.0, 30.0, 30.0), 0.9);
    assert!(
        t.step(21, std::slice::from_ref(&jump)).unwrap().assignments[0]
            .unwrap()
            .new_track
    );
    for frame in 22..=23 {
        t.step(frame, std::slice::from_ref(&jump)).unwrap();
    }
    assert_eq!(t.tracks().len(), 3, "unseen for 3 = max_age frames: kept");
    t.step(24, &[jump]).unwrap();
    assert_eq!(
        t.tracks().len(),
        1,
        "tracks unseen for 4 > max_age frames are deleted"
    );
}

#[test]
fn sort_min_hits_counts_updates_after_birth() {
    let mut t = SortTracker::new(SortConfig {
        min_hits: 3,
        ..SortConfig::default()
    })
    .unwrap();
    let b = Detection::boxed(BoxXywh::new(10.0, 10.0, 30.0, 30.0), 0.9);
    let late = Detection::boxed(BoxXywh::new(300.0, 10.0, 30.0, 30.0), 0.9);
    // Frames 1-3 are SORT's warm-up (frame_count <= min_hits): everything reported.
    for frame in 1..=3 {
        assert!(
            t.step(frame, std::slice::from_ref(&b)).unwrap().assignments[0]
                .unwrap()
                .reported
        );
    }
    let reported: Vec<bool> = (4..=8)
        .map(|frame| {
            let r = t.step(frame, &[b.clone(), late.clone()]).unwrap();
            assert!(r.assignments[0].unwrap().reported);
            r.assignments[1].unwrap().reported
        })
        .collect();
    // Born at frame 4 (streak 0), streak 1, 2, 3 at frames 5, 6, 7.
    assert_eq!(reported, vec![false, false, false, true, true]);
}

#[test]
fn invalid_configurations_are_refused() {
    assert!(
        HybridTracker::new(HybridConfig {
            weight: 1.5,
            ..HybridConfig::default()
        })
        .is_err()
    );
    assert!(
        HybridTracker::new(HybridConfig {
            mahalanobis_gate: 0.0,
            ..HybridConfig::default()
        })
        .is_err()
    );
    assert!(
        MotDetrTracker::new(MotDetrConfig {
            cosine_gate: f64::NAN,
            ..MotDetrConfig::default()
        })
        .is_err()
    );
    let mut c = Position3dConfig::default();
    c.filter.measurement_variance = -1.0;
    let e = Position3dTracker::new(c).unwrap_err();
    assert!(e.to_string().contains("measurement_variance"), "{e}");
    assert!(
        SortTracker::new(SortConfig {
            min_iou: 2.0,
            ..SortConfig::default()
        })
        .is_err()
    );
}

#[test]
fn run_sequence_names_the_file_line_of_a_bad_detection() {
    let text = concat!(
        r#"{"frame": 1, "bbox": [0, 0, 10, 10], "score": 0.9, "embedding": [1, 0]}"#,
        "\n",
        r#"{"frame": 3, "bbox": [0, 0, 10, 10], "score": 0.9, "embedding": [1, 0]}"#,
        "\n",
        r#"{"frame": 3, "bbox": [0, 0, 10, -4], "score": 0.9, "embedding": [0, 1]}"#,
        "\n",
    );
    let seq = DetectionSequence::parse(text, Path::new("dets.jsonl")).unwrap();
    let mut t = TrackerKind::MotDetr.build_default();
    match run_sequence(t.as_mut(), &seq) {
        Err(e @ SequenceError::AtLine { line: 3, .. }) => {
            assert!(e.to_string().starts_with("dets.jsonl, line 3:"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    // Without the bad line: 3 frames stepped (frame 2 empty), the same object twice.
    let good: String = text.lines().take(2).map(|l| format!("{l}\n")).collect();
    let seq = DetectionSequence::parse(&good, Path::new("dets.jsonl")).unwrap();
    let mut t = TrackerKind::MotDetr.build_default();
    let out = run_sequence(t.as_mut(), &seq).unwrap();
    assert_eq!(out.frames, 3);
    assert_eq!(out.rows.len(), 2);
    assert!(out.rows.iter().all(|r| r.id == 1));
}

/// `TrackerKind::build`: each option reaches the trackers that have the setting (here the
/// age limit, which deletes an unseen track), the others ignore it, and an invalid value
/// is refused naming its field.
#[test]
fn tracker_options_reach_every_tracker_that_has_the_setting() {
    let aged = TrackerOptions {
        max_age: Some(1),
        min_iou: Some(0.5),
        ..TrackerOptions::default()
    };
    for kind in TrackerKind::ALL {
        let live_after_gap = |options: &TrackerOptions| {
            let mut t = kind.build(options).unwrap();
            assert_eq!(t.name(), kind.name());
            t.step(1, &[det(0, 0.0)]).unwrap();
            for frame in 2..=6 {
                t.step(frame, &[]).unwrap();
            }
            t.tracks().len()
        };
        assert_eq!(
            live_after_gap(&aged),
            0,
            "{kind:?} kept a track unseen for 5 frames"
        );
        // Without the option: MOT-DETR, Hybrid and 3D position keep tracks for ever, SORT
        // deletes after its default 3 frames, JDE after 30.
        let kept = live_after_gap(&TrackerOptions::default());
        assert_eq!(kept, usize::from(kind != TrackerKind::Sort), "{kind:?}");
    }
    let bad = TrackerOptions {
        cosine_gate: Some(f64::NAN),
        ..TrackerOptions::default()
    };
    for kind in [TrackerKind::MotDetr, TrackerKind::Hybrid] {
        let e = kind.build(&bad).err().expect("a NaN gate is refused");
        assert_eq!(e.field, "cosine_gate", "{kind:?}: {e}");
    }
    // SORT has no cosine gate: the option does not concern it.
    assert!(TrackerKind::Sort.build(&bad).is_ok());
}

//! End to end through files: JSON Lines in, MOTChallenge / JSON / PLY out, read
//! back by the metrics crate's MOTChallenge reader.

mod sim;

use motdetr_track::nalgebra::Vector3;
use motdetr_track::{
    DetectionSequence, ObjectMap, PlyFormat, PlyOptions, TrackerKind, evaluate_map, run_sequence,
    write_outputs,
};
use sim::{SimConfig, simulate};

#[test]
fn files_round_trip_and_score() {
    let seq = simulate(&SimConfig::default(), 42);
    let dir = tempfile::tempdir().unwrap();
    let detections = dir.path().join("detections.jsonl");
    std::fs::write(&detections, sim::to_jsonl(&seq, 6)).unwrap();

    let parsed = DetectionSequence::read(&detections).unwrap();
    let mut tracker = TrackerKind::MotDetr.build_default();
    let out = run_sequence(tracker.as_mut(), &parsed).unwrap();
    let map = tracker.map();
    let ply = PlyOptions {
        format: PlyFormat::Ascii,
        ..PlyOptions::default()
    };
    let paths = write_outputs(&dir.path().join("out"), &out.rows, &map, &[], &ply).unwrap();

    // tracker.txt is what TrackEval scores: read it with the metrics crate's reader.
    let rows = motdetr_metrics::motchallenge::read_file(&paths.tracker_txt).unwrap();
    assert_eq!(rows.len(), out.rows.len());
    let r =
        motdetr_metrics::evaluate_sequence(&seq.gt_rows, &rows, Some(seq.frames.len())).unwrap();
    assert!(r.metrics()["HOTA"] >= 0.99, "{}", r.metrics()["HOTA"]);

    // map.json round-trips.
    let back: ObjectMap =
        serde_json::from_str(&std::fs::read_to_string(&paths.map_json).unwrap()).unwrap();
    assert_eq!(back, map);
    assert_eq!(back.tracker, "motdetr");

    // The map's positions are within a few mm of the truth (5 mm noise per view, averaged).
    let truth: Vec<Vector3<f64>> = seq.scene.centres.clone();
    let e = evaluate_map(&map.located(1), &truth, 0.05).unwrap();
    assert_eq!(e.spurious, 0);
    assert!(e.mean_error < 0.005, "{e:?}");
    assert_eq!(e.matched + e.missed, truth.len());
    assert_eq!(e.count_error, -(e.missed as i64));

    // map.ply: declared counts match the body.
    let ply_text = std::fs::read_to_string(&paths.map_ply).unwrap();
    let located = map.located(1).len();
    assert!(ply_text.contains(&format!("element vertex {}\n", located * 42)));
    assert!(ply_text.contains(&format!("element face {}\n", located * 80)));
    let body = ply_text.split("end_header\n").nth(1).unwrap();
    assert_eq!(body.lines().count(), located * (42 + 80));
    assert!(!dir.path().join("out/map.ply.tmp").exists());
}

#[test]
fn the_same_seed_gives_the_same_files() {
    let a = sim::to_jsonl(&simulate(&SimConfig::default(), 7), 6);
    let b = sim::to_jsonl(&simulate(&SimConfig::default(), 7), 6);
    assert_eq!(a, b);
    let c = sim::to_jsonl(&simulate(&SimConfig::default(), 8), 6);
    assert_ne!(a, c);
}

//! Rerun recordings (feature `rerun`) of a small generated sequence, read back with Rerun's
//! own decoder: every entity on every frame of the `frame` timeline, and the identity
//! switches marked are the row's `IDSW`; and of a detections file.
#![cfg(feature = "rerun")]

mod common;

use motdetr_data::Dataset;
use motdetr_eval::recording::{
    CLOUD_EVERY, drawn_sequences, find_sequence, record_detections_file, record_sequence,
    record_sequences,
};
use motdetr_eval::{ExperimentChoice, Input, Options, Quiet, evaluate, oracle_detections};
use motdetr_synth::dataset::CameraMode;
use motdetr_track::{DetectionSequence, TrackerKind, TrackerOptions};
use motdetr_viz::recording::{paths, read_summary};

const LEN: usize = 6;

#[test]
fn a_replayed_sequence_reads_back_with_its_frames_entities_and_switches() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::dataset(dir.path(), "robot", CameraMode::Robot, 12);
    let dataset = Dataset::open(&data).unwrap();
    // The oracle, with every third view's embeddings turned around: MOT-DETR's cosine gate
    // then starts new tracks there, which are identity switches.
    let mut set = oracle_detections(&dataset, "oracle", Input::ThreeD).unwrap();
    for (k, dets) in set.views.values_mut().enumerate() {
        if k % 3 == 1 {
            for d in dets.iter_mut() {
                d.embedding.iter_mut().for_each(|x| *x = -*x);
            }
        }
    }
    let mut o = Options::new(&data, vec![set]);
    o.experiment = ExperimentChoice::RealSort;
    o.reps = 1;
    o.len = LEN;
    o.seed = 5;
    let report = evaluate(&o, &mut Quiet).unwrap();
    let seq = find_sequence(&report, None).unwrap();
    assert_eq!(seq.spec.views.len(), LEN);

    let mut switches = 0.0;
    for (m, method) in report.methods.iter().enumerate() {
        let path = dir.path().join(format!("row{m}.rrd"));
        let written = record_sequence(&report, &o, m, seq, &path, CLOUD_EVERY).unwrap();
        assert_eq!(written.frames, LEN);
        let idsw = report.clean[0].reps[0].methods[m].sequences[&seq.spec.name]["IDSW"];
        assert_eq!(written.id_switches as f64, idsw, "{}", method.name);
        switches += idsw;

        let summary = read_summary(&path).unwrap();
        assert_eq!(
            summary.frames,
            (1..=LEN as i64).collect(),
            "{}",
            method.name
        );
        for entity in paths::PER_FRAME {
            assert_eq!(
                summary.entities.get(entity),
                Some(&LEN),
                "{entity}: {summary:?}"
            );
        }
        assert_eq!(summary.entities.get(paths::IMAGE), Some(&(2 * LEN)));
        assert_eq!(
            summary
                .entities
                .get(paths::SWITCH_LOG)
                .copied()
                .unwrap_or(0) as f64,
            idsw
        );
    }
    assert!(
        switches > 0.0,
        "the turned embeddings must make identity switches"
    );

    // One file per drawn sequence in a folder, named by experiment, repetition and sequence.
    let out = dir.path().join("all");
    let mut heard = 0;
    let written = record_sequences(&report, &o, 0, &out, 0, &mut |_| heard += 1).unwrap();
    assert_eq!(written.len(), drawn_sequences(&report).len());
    assert_eq!(heard, written.len());
    let first = &written[0].path;
    assert_eq!(first, &out.join(seq.file_name()));
    assert!(
        seq.file_name().starts_with("real-sort-rep1-"),
        "{}",
        seq.file_name()
    );
    // Without a cloud (cloud_every 0) the points entity is still logged, empty.
    assert_eq!(
        read_summary(first).unwrap().entities.get(paths::POINTS),
        Some(&LEN)
    );

    // Bad choices name what is wrong.
    let e = find_sequence(&report, Some("nope"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope") && e.contains(&seq.spec.name), "{e}");
    let e = record_sequence(&report, &o, 9, seq, &dir.path().join("x.rrd"), 1).unwrap_err();
    assert!(e.to_string().contains("rows"), "{e}");
    let e = record_sequence(&report, &o, 0, seq, &dir.path().join("no/x.rrd"), 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not exist"), "{e}");
}

#[test]
fn a_detections_file_reads_back_with_every_frame_empty_ones_included() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("dets.jsonl");
    // Frames 1, 2 and 4: frame 3 is empty but still a frame of the recording.
    let line = |frame: u32, x: f64, e: f32| {
        format!(
            "{{\"frame\": {frame}, \"bbox\": [{x}, 10, 20, 20], \"score\": 0.9, \
             \"embedding\": [{e}, 0.1], \"position\": [{}, 0.0, 1.0]}}\n",
            x / 100.0
        )
    };
    let text = [line(1, 10.0, 1.0), line(2, 12.0, 1.0), line(4, 14.0, 1.0)].concat();
    std::fs::write(&file, text).unwrap();
    let sequence = DetectionSequence::read(&file).unwrap();
    let mut tracker = TrackerKind::MotDetr
        .build(&TrackerOptions::default())
        .unwrap();
    let path = dir.path().join("track.rrd");
    let written =
        record_detections_file(tracker.as_mut(), &sequence, &[], &[[0.1, 0.0, 1.0]], &path)
            .unwrap();
    assert_eq!(written.frames, 4);
    let summary = read_summary(&path).unwrap();
    assert_eq!(summary.frames, (1..=4).collect());
    for entity in [paths::BOXES, paths::TRACKS, paths::MAP, paths::TRUTH] {
        assert_eq!(
            summary.entities.get(entity),
            Some(&4),
            "{entity}: {summary:?}"
        );
    }
    // No views: no camera or image.
    assert!(!summary.entities.contains_key(paths::IMAGE));
}

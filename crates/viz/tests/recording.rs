//! The Rerun recording (feature `rerun`): a few hand-made frames written and read back with
//! Rerun's own decoder (entities, rows per entity, the `frame` timeline), and bad input
//! refused with errors that name the frame and the value, leaving no file behind.
#![cfg(feature = "rerun")]

use motdetr_data::RgbImage;
use motdetr_geometry::{BoxXywh, CameraPose, Intrinsics};
use motdetr_viz::VizError;
use motdetr_viz::recording::{
    CloudPoint, FrameBox, FrameCamera, FrameData, FramePosition, MapEntry, SwitchMark,
    TrackingRecording, paths, read_summary,
};
use std::path::Path;

fn camera() -> FrameCamera {
    FrameCamera {
        pose: CameraPose::look_at(
            [0.0, -1.0, 0.5].into(),
            [0.0, 0.0, 0.5].into(),
            nalgebra::Vector3::z(),
        )
        .unwrap(),
        intrinsics: Intrinsics::new(40.0, 40.0, 15.5, 11.5, 32, 24).unwrap(),
    }
}

fn frame<'a>(t: u32, image: &'a RgbImage, cloud: &'a [CloudPoint]) -> FrameData<'a> {
    let x = t as f64;
    FrameData {
        frame: t,
        camera: Some(camera()),
        image: Some(image),
        cloud,
        boxes: vec![
            FrameBox {
                bbox: BoxXywh::new(2.0 + x, 3.0, 6.0, 5.0),
                id: Some(1),
                score: Some(0.9),
            },
            FrameBox {
                bbox: BoxXywh::new(20.0, 10.0, 4.0, 4.0),
                id: None,
                score: Some(0.3),
            },
        ],
        positions: vec![FramePosition {
            id: 1,
            position: [0.01 * x, 0.0, 0.5],
        }],
        map: vec![MapEntry {
            id: 1,
            position: [0.01 * x, 0.0, 0.5],
            covariance: [[1e-4, 2e-5, 0.0], [2e-5, 4e-4, 0.0], [0.0, 0.0, 9e-4]],
        }],
        truth_boxes: vec![FrameBox {
            bbox: BoxXywh::new(2.0 + x, 3.0, 6.0, 5.0),
            id: Some(7),
            score: None,
        }],
        truth_positions: vec![FramePosition {
            id: 7,
            position: [0.01 * x, 0.0, 0.5],
        }],
        switches: if t == 2 {
            vec![SwitchMark {
                gt_id: 7,
                from: 3,
                to: 1,
            }]
        } else {
            vec![]
        },
    }
}

fn image() -> RgbImage {
    RgbImage::new(32, 24, (0..32 * 24 * 3).map(|i| (i % 251) as u8).collect()).unwrap()
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn a_recording_reads_back_with_every_entity_on_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.rrd");
    let img = image();
    let cloud = [
        CloudPoint {
            position: [0.0, 0.0, 0.5],
            colour: [200, 10, 10],
        },
        CloudPoint {
            position: [0.1, 0.0, 0.6],
            colour: [10, 200, 10],
        },
    ];
    let mut rec = TrackingRecording::create(&path, "three frames").unwrap();
    for t in 1..=3 {
        rec.log_frame(&frame(t, &img, &cloud)).unwrap();
    }
    // Written aside until finished.
    assert!(!path.exists());
    let written = rec.finish().unwrap();
    assert_eq!((written.frames, written.id_switches), (3, 1));
    assert_eq!(leftovers(dir.path()), ["run.rrd"]);

    let summary = read_summary(&path).unwrap();
    assert_eq!(summary.frames, (1..=3).collect());
    for entity in paths::PER_FRAME {
        assert_eq!(
            summary.entities.get(entity),
            Some(&3),
            "{entity}: {summary:?}"
        );
    }
    // The image entity holds the pinhole and the picture: two rows per frame.
    assert_eq!(summary.entities.get(paths::IMAGE), Some(&6), "{summary:?}");
    // One switch, one line; the world's axes are static.
    assert_eq!(summary.entities.get(paths::SWITCH_LOG), Some(&1));
    assert_eq!(summary.entities.get(paths::WORLD), Some(&0));
}

#[test]
fn bad_input_is_refused_naming_the_frame_and_the_value_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let img = image();

    // A missing folder is named.
    let missing = dir.path().join("nope/run.rrd");
    let e = TrackingRecording::create(&missing, "x").err().unwrap();
    assert!(
        e.to_string().contains("nope") && e.to_string().contains("does not exist"),
        "{e}"
    );
    let e = TrackingRecording::create(dir.path(), "x").err().unwrap();
    assert!(e.to_string().contains("is a folder"), "{e}");

    let path = dir.path().join("bad.rrd");
    let mut rec = TrackingRecording::create(&path, "bad").unwrap();
    let mut f = frame(1, &img, &[]);
    f.positions[0].position[1] = f64::NAN;
    let e = rec.log_frame(&f).unwrap_err();
    assert!(matches!(e, VizError::Input { .. }));
    assert!(e.to_string().contains("frame 1: track 1's position"), "{e}");
    let mut f = frame(1, &img, &[]);
    f.map[0].covariance[2][2] = f64::INFINITY;
    let e = rec.log_frame(&f).unwrap_err().to_string();
    assert!(e.contains("map object 1"), "{e}");
    let mut f = frame(1, &img, &[]);
    f.truth_boxes[0].bbox.w = f64::NAN;
    let e = rec.log_frame(&f).unwrap_err().to_string();
    assert!(e.contains("ground-truth box of id Some(7)"), "{e}");
    let small = RgbImage::new(2, 2, vec![0; 12]).unwrap();
    let e = rec
        .log_frame(&frame(1, &small, &[]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("2 x 2") && e.contains("32 x 24"), "{e}");
    let nan_cloud = [CloudPoint {
        position: [f32::NAN, 0.0, 0.0],
        colour: [0, 0, 0],
    }];
    let e = rec
        .log_frame(&frame(1, &img, &nan_cloud))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cloud point"), "{e}");
    // An empty frame is fine; frames must increase.
    rec.log_frame(&FrameData {
        frame: 4,
        ..Default::default()
    })
    .unwrap();
    let e = rec.log_frame(&frame(4, &img, &[])).unwrap_err().to_string();
    assert!(
        e.contains("frame 4") && e.contains("last one logged was 4"),
        "{e}"
    );
    assert_eq!(rec.frames(), 1);
    // Dropped unfinished: nothing is left, not even the temporary file.
    drop(rec);
    assert!(
        leftovers(dir.path()).is_empty(),
        "{:?}",
        leftovers(dir.path())
    );

    // A recording without frames is refused at the end, and leaves nothing.
    let rec = TrackingRecording::create(&path, "empty").unwrap();
    let e = rec.finish().unwrap_err().to_string();
    assert!(e.contains("no frame was logged"), "{e}");
    assert!(leftovers(dir.path()).is_empty());
    // Not a recording: the decoder's refusal, naming the file.
    let junk = dir.path().join("junk.rrd");
    std::fs::write(&junk, b"not an rrd").unwrap();
    let e = read_summary(&junk).unwrap_err().to_string();
    assert!(e.contains("junk.rrd"), "{e}");
}

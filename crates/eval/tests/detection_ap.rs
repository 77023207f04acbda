//! COCO detection accuracy of a per-view detections file on its dataset: the oracle's
//! boxes score 1, shifted boxes less, fewer detections less; errors name the view or split.

mod common;

use motdetr_data::{Dataset, Split};
use motdetr_eval::{EvalError, Input, detection_accuracy, oracle_detections};
use motdetr_synth::dataset::CameraMode;

#[test]
fn oracle_boxes_score_one_and_worse_boxes_less() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = Dataset::open(common::dataset(tmp.path(), "random", CameraMode::Random, 6)).unwrap();
    let oracle = oracle_detections(&ds, "gt", Input::ThreeD).unwrap();
    let perfect = detection_accuracy(&ds, &oracle, Some(Split::Test)).unwrap();
    assert_eq!(perfect.ap, 1.0, "{perfect:?}");
    assert_eq!(perfect.ap50, 1.0);

    // Every box moved by a third of its width: still found at IoU 0.5 only for some.
    let mut shifted = oracle.clone();
    for d in shifted.views.values_mut().flatten() {
        d.bbox[0] += d.bbox[2] / 3.0;
    }
    let s = detection_accuracy(&ds, &shifted, Some(Split::Test)).unwrap();
    assert!(s.ap < perfect.ap && s.ap75 < 1.0, "{s:?}");
    // Half the detections dropped: recall, hence AP, falls.
    let mut half = oracle.clone();
    for d in half.views.values_mut() {
        d.truncate(d.len() / 2);
    }
    let h = detection_accuracy(&ds, &half, None).unwrap();
    assert!(h.ap < 0.9 && h.ar100 < 0.9, "{h:?}");

    // A view the dataset lacks is named; a split the file has no view of is refused.
    let mut foreign = oracle.clone();
    let first = foreign.views.values().next().unwrap().clone();
    foreign.views.insert("plant_999_00000".into(), first);
    let err = detection_accuracy(&ds, &foreign, None).unwrap_err();
    assert!(matches!(err, EvalError::Detections { .. }));
    assert!(err.to_string().contains("plant_999_00000"), "{err}");
    let err = detection_accuracy(&ds, &oracle, Some(Split::Train)).unwrap_err();
    assert!(err.to_string().contains("train"), "{err}");
}

//! COCO bbox AP against pycocotools: every case under `tests/data/oracle/detection/` (the
//! metric reference cases, committed; plus `$MOTDETR_ORACLE/detection/` when that is set)
//! and under `tests/data/coco/` (extra cases made by `tests/data/coco/make_cases.py`), all
//! 12 numbers within 1e-9, plus the per-IoU and per-category AP and the printed summary.
//! A missing case folder or expected file fails the test.

use std::path::{Path, PathBuf};

use motdetr_integration_tests::{case_dirs, oracle_dirs, vendored_oracle_dir, workspace_root};
use motdetr_metrics::coco::{self, CocoDets, CocoGt, CocoStats};
use serde_json::Value;

const TOL: f64 = 1e-9;

/// The committed pycocotools reference case (tests/data/oracle/README.md).
const ORACLE_CASES: [&str; 1] = ["det_simple"];

/// The cases of `tests/data/coco/` (make_cases.py).
const EXTRA_CASES: [&str; 4] = [
    "crowd_multi_category",
    "gt_id_zero",
    "many_images_maxdets",
    "no_small_area_field",
];

/// The files every COCO case holds.
const CASE_FILES: [&str; 3] = ["gt.json", "detections.json", "expected.json"];

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn load(dir: &Path) -> (CocoGt, CocoDets, Value) {
    let gt = CocoGt::from_json_file(dir.join("gt.json")).unwrap();
    let dets = CocoDets::from_json_file(dir.join("detections.json")).unwrap();
    (gt, dets, read_json(&dir.join("expected.json")))
}

/// Checks one case; returns (name, largest absolute difference, number of
/// stats equal to the bit).
fn check_case(dir: &Path) -> (String, f64, usize) {
    let name = dir.file_name().unwrap().to_string_lossy().to_string();
    let (gt, dets, expected) = load(dir);
    let evaluation = coco::evaluate_full(&gt, &dets).unwrap();
    let stats = evaluation.stats();
    let metrics = &expected["metrics"];
    let mut worst = 0.0f64;
    let mut exact = 0;
    for (key, got) in CocoStats::NAMES.iter().zip(stats.to_array()) {
        let want = metrics[*key]
            .as_f64()
            .unwrap_or_else(|| panic!("{name}: expected.json has no metrics.{key}"));
        let diff = (got - want).abs();
        assert!(
            diff <= TOL,
            "{name}: {key} = {got}, pycocotools {want} (diff {diff:e})"
        );
        worst = worst.max(diff);
        exact += usize::from(got.to_bits() == want.to_bits());
    }
    // The map and the getter agree with the fields.
    assert_eq!(stats.to_map().len(), 12);
    assert_eq!(stats.get("AP75"), Some(stats.ap75));

    if let Some(per_iou) = expected.get("AP_per_iou_threshold") {
        let thresholds = per_iou["iou"].as_array().unwrap();
        let aps = per_iou["AP"].as_array().unwrap();
        let got = evaluation.ap_per_iou_threshold();
        assert_eq!(
            got.len(),
            thresholds.len(),
            "{name}: number of IoU thresholds"
        );
        for ((t, ap), (gt_t, gt_ap)) in got.iter().zip(thresholds.iter().zip(aps)) {
            assert_eq!(
                *t,
                gt_t.as_f64().unwrap(),
                "{name}: IoU threshold (numpy linspace bits)"
            );
            let want = gt_ap.as_f64().unwrap();
            assert!(
                (ap - want).abs() <= TOL,
                "{name}: AP@{t} = {ap}, pycocotools {want}"
            );
        }
    }
    if let Some(per_cat) = expected
        .get("AP_per_category_iou_50_95")
        .and_then(Value::as_object)
    {
        let got = evaluation.ap_per_category();
        assert_eq!(got.len(), per_cat.len(), "{name}: number of categories");
        for (id, ap) in got {
            let want = per_cat[&id.to_string()].as_f64().unwrap();
            assert!(
                (ap - want).abs() <= TOL,
                "{name}: AP of category {id} = {ap}, pycocotools {want}"
            );
        }
    }
    if let Some(table) = expected
        .get("coco_summarize_stdout")
        .and_then(Value::as_str)
    {
        assert_eq!(stats.summary_table(), table, "{name}: summarize() output");
    }
    // The checkpoint-selection shortcut gives AP50 to the bit.
    let ap50 = coco::ap_at_iou(&gt, &dets, 0.5).unwrap();
    assert_eq!(
        ap50.to_bits(),
        stats.ap50.to_bits(),
        "{name}: ap_at_iou(0.5) {ap50} vs AP50 {}",
        stats.ap50
    );
    (name, worst, exact)
}

fn check_all(dirs: &[PathBuf]) -> usize {
    for dir in dirs {
        let (name, worst, exact) = check_case(dir);
        eprintln!("{name}: 12 stats within {worst:e} of pycocotools, {exact}/12 equal to the bit");
    }
    dirs.len()
}

#[test]
fn oracle_detection_cases_match_pycocotools() {
    let vendored = vendored_oracle_dir();
    let mut n = 0;
    for oracle in oracle_dirs() {
        let names: &[&str] = if oracle == vendored {
            &ORACLE_CASES
        } else {
            &[]
        };
        n += check_all(&case_dirs(&oracle, "detection", names, &CASE_FILES));
    }
    assert!(n >= ORACLE_CASES.len(), "{n} cases checked");
}

#[test]
fn extra_pycocotools_cases_match() {
    let root = workspace_root().join("tests/data");
    let n = check_all(&case_dirs(&root, "coco", &EXTRA_CASES, &CASE_FILES));
    assert!(n >= EXTRA_CASES.len(), "{n} cases checked");
}

#[test]
fn in_memory_ground_truth_gives_the_same_numbers_as_the_file() {
    let root = workspace_root().join("tests/data/coco/crowd_multi_category");
    let (gt, dets, _) = load(&root);
    let images = gt
        .image_ids()
        .iter()
        .map(|&id| coco::CocoImage { id })
        .collect();
    let rebuilt = CocoGt::new(images, gt.categories().to_vec(), gt.annotations().to_vec()).unwrap();
    let rebuilt_dets = CocoDets::new(dets.detections().to_vec()).unwrap();
    assert_eq!(
        coco::evaluate(&rebuilt, &rebuilt_dets).unwrap(),
        coco::evaluate(&gt, &dets).unwrap()
    );
}

#[test]
fn unknown_image_in_results_file_is_an_error_naming_the_file() {
    let root = workspace_root().join("tests/data/coco/gt_id_zero");
    let gt = CocoGt::from_json_file(root.join("gt.json")).unwrap();
    let text = r#"[{"image_id": 123456, "category_id": 1, "bbox": [1, 2, 3, 4], "score": 0.5}]"#;
    let dets = CocoDets::from_json_str(text, "bad_detections.json").unwrap();
    let e = coco::evaluate(&gt, &dets).unwrap_err().to_string();
    assert!(
        e.contains("bad_detections.json") && e.contains("[0].image_id") && e.contains("123456"),
        "{e}"
    );
}

//! A COCO results list from arbitrary bytes, evaluated against a fixed ground
//! truth (crowd and regular boxes, two categories): parsing and evaluation never
//! panic; an accepted list gives stats in [0, 1] or -1, and `ap_at_iou(0.5)`
//! equals AP50 to the bit.
#![no_main]

use libfuzzer_sys::fuzz_target;
use motdetr_metrics::coco::{self, CocoDets, CocoGt};

const GT: &str = r#"{"images": [{"id": 1}, {"id": 2}, {"id": 3}],
 "categories": [{"id": 1, "name": "tomato"}, {"id": 2, "name": "peduncle"}],
 "annotations": [
  {"id": 1, "image_id": 1, "category_id": 1, "bbox": [10, 10, 20, 20], "area": 400, "iscrowd": 0},
  {"id": 2, "image_id": 1, "category_id": 1, "bbox": [50, 50, 100, 80], "area": 8000, "iscrowd": 0},
  {"id": 3, "image_id": 1, "category_id": 2, "bbox": [0, 0, 200, 200], "area": 30000, "iscrowd": 1},
  {"id": 4, "image_id": 2, "category_id": 1, "bbox": [5, 5, 120, 100], "area": 12000, "iscrowd": 0},
  {"id": 5, "image_id": 2, "category_id": 2, "bbox": [40, 40, 10, 10], "area": 100, "iscrowd": 0}]}"#;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let gt = CocoGt::from_json_str(GT, "gt.json").expect("the fixed ground truth is valid");
    let Ok(dets) = CocoDets::from_json_str(text, "fuzz-dets.json") else {
        return;
    };
    let Ok(stats) = coco::evaluate(&gt, &dets) else {
        return; // a detection on an unknown image: refused, as pycocotools does
    };
    for v in stats.to_array() {
        assert!(
            v == -1.0 || (0.0..=1.0).contains(&v),
            "stat {v} out of range: {stats:?}"
        );
    }
    let ap50 = coco::ap_at_iou(&gt, &dets, 0.5).expect("same input as evaluate");
    assert_eq!(ap50.to_bits(), stats.ap50.to_bits());
});

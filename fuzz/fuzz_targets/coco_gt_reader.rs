//! COCO ground-truth JSON from arbitrary bytes: parsing never panics, and a
//! ground truth that parses evaluates (against its own boxes as detections and
//! against an empty results list) without panicking, with every stat in [0, 1] or -1.
#![no_main]

use libfuzzer_sys::fuzz_target;
use motdetr_metrics::coco::{self, CocoDetection, CocoDets, CocoGt};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(gt) = CocoGt::from_json_str(text, "fuzz-gt.json") else {
        return;
    };
    // The ground truth's own boxes as detections, distinct scores.
    let n = gt.annotations().len().max(1) as f64;
    let dets: Vec<CocoDetection> = gt
        .annotations()
        .iter()
        .enumerate()
        .map(|(i, a)| CocoDetection {
            image_id: a.image_id,
            category_id: a.category_id,
            bbox: a.bbox,
            score: 1.0 - i as f64 / n,
        })
        .collect();
    for dets in [dets, Vec::new()] {
        let dets = CocoDets::new(dets).expect("boxes from a valid ground truth are valid");
        let stats = coco::evaluate(&gt, &dets).expect("detections on the ground truth's images");
        for v in stats.to_array() {
            assert!(
                v == -1.0 || (0.0..=1.0).contains(&v),
                "stat {v} out of range: {stats:?}"
            );
        }
    }
});

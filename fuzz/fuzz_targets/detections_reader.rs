//! The tracker's JSON-lines detections file from arbitrary bytes: `parse` never panics;
//! an accepted file has frames in increasing order within the supported range, one line
//! number per detection. Memory is checked by the runner's `-malloc_limit_mb`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use motdetr_track::detections_file::{DetectionSequence, MAX_FRAMES};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(seq) = DetectionSequence::parse(text, Path::new("fuzz.jsonl")) else {
        return;
    };
    let mut last = 0;
    for f in &seq.frames {
        assert!(f.frame > last && f.frame <= MAX_FRAMES, "frame {}", f.frame);
        assert_eq!(f.detections.len(), f.lines.len());
        last = f.frame;
    }
});

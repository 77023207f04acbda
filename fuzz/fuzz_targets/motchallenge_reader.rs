//! MOTChallenge text from arbitrary bytes: `parse_str` never panics; rows it
//! accepts survive `to_text` -> `parse_str` unchanged; small ground-truth /
//! tracker pairs (the input split at the first `#` line) evaluate without panicking.
#![no_main]

use libfuzzer_sys::fuzz_target;
use motdetr_metrics::{mot, motchallenge};

/// Keeps evaluation cheap: the evaluator allocates per frame and per id pair.
const MAX_FRAME: u32 = 200;
const MAX_ROWS: usize = 400;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (gt_text, trk_text) = text.split_once("\n#\n").unwrap_or((text, ""));
    let (Ok(gt), Ok(trk)) = (
        motchallenge::parse_str(gt_text, "fuzz-gt.txt"),
        motchallenge::parse_str(trk_text, "fuzz-tracker.txt"),
    ) else {
        return;
    };
    for rows in [&gt, &trk] {
        let again = motchallenge::parse_str(&motchallenge::to_text(rows), "roundtrip")
            .expect("to_text output parses");
        assert_eq!(&again, rows, "to_text -> parse_str changed the rows");
    }
    let small = |rows: &[motchallenge::MotRow]| {
        rows.len() <= MAX_ROWS && rows.iter().all(|r| r.frame <= MAX_FRAME)
    };
    if small(&gt) && small(&trk) {
        let _ = mot::evaluate_sequence(&gt, &trk, None);
    }
});

//! Memory is bounded by the input's size, not by the numbers in it: a huge value in any
//! numeric field of a MOTChallenge row, in `seqLength` or in `num_frames` either is
//! refused or costs no more than a small input does. A counting global allocator measures
//! the peak of each case; everything runs in one test so that no other test's allocations
//! land in a measurement.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use motdetr_metrics::{mot, motchallenge};

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Peak bytes allocated while `f` runs, above what was allocated before it.
fn peak_of(f: impl FnOnce()) -> usize {
    let base = CURRENT.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    f();
    PEAK.load(Ordering::Relaxed) - base
}

/// Parses both texts and evaluates them (errors are fine; only memory is measured).
fn evaluate(gt: &str, tracker: &str, num_frames: Option<usize>) {
    let (Ok(gt), Ok(tr)) = (
        motchallenge::parse_str(gt, "gt.txt"),
        motchallenge::parse_str(tracker, "tracker.txt"),
    ) else {
        return;
    };
    let _ = mot::evaluate_sequence(&gt, &tr, num_frames);
}

#[test]
fn huge_numbers_do_not_allocate_in_proportion() {
    const LIMIT: usize = 4 << 20;
    let gt = "1,1,10,10,5,5,1,-1,-1,-1\n2,1,11,10,5,5,1,-1,-1,-1\n";
    let small = peak_of(|| evaluate(gt, gt, None));
    assert!(small < LIMIT, "a two-row sequence took {small} bytes");
    // One huge value per column of a tracker row (frame, id, left, top, width, height,
    // conf, x, y, z), each as an integer and as a float.
    let base = ["1", "1", "10", "10", "5", "5", "1", "-1", "-1", "-1"];
    for column in 0..base.len() {
        for huge in [
            "1000000000",
            "9223372036854775807",
            "-9223372036854775808",
            "99999999999999999999999999",
            "1e300",
        ] {
            let mut row = base;
            row[column] = huge;
            let tracker = format!("1,2,10,10,5,5,1,-1,-1,-1\n{}\n", row.join(","));
            let bytes = peak_of(|| evaluate(gt, &tracker, None));
            assert!(
                bytes < LIMIT,
                "column {column} = {huge}: {bytes} bytes for a two-row file"
            );
        }
    }
    // Two ids at the ends of the i64 range: relabelled by hashing, not by a table.
    let ids = "1,-9223372036854775808,10,10,5,5\n1,9223372036854775807,20,10,5,5\n";
    let bytes = peak_of(|| evaluate(ids, ids, None));
    assert!(bytes < LIMIT, "extreme ids: {bytes} bytes");
    // The control: a sequence as long as allowed costs its frames, and the count sees it.
    let bytes = peak_of(|| evaluate(gt, gt, Some(motchallenge::MAX_FRAMES)));
    assert!(bytes > LIMIT, "the counting allocator missed {bytes} bytes");
    // The sequence length from the caller and from seqinfo.ini.
    let bytes = peak_of(|| evaluate(gt, gt, Some(1_000_000_000)));
    assert!(bytes < LIMIT, "num_frames 1e9: {bytes} bytes");
    let bytes = peak_of(|| {
        let _ = motchallenge::parse_seqinfo(
            "[Sequence]\nseqLength=1000000000\n",
            Path::new("seqinfo.ini"),
        );
    });
    assert!(bytes < LIMIT, "seqLength 1e9: {bytes} bytes");
}

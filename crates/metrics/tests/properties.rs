//! Properties every TrackEval-compatible evaluation must have, on random
//! sequences: relabelling ids changes nothing, a tracker that reproduces the
//! ground truth scores 1, the order of the lines in a file does not matter,
//! zero-marked GT rows are ignored. Plus reader errors naming file and line.

use motdetr_metrics::mot::{self, INTEGER_METRICS, MotResult};
use motdetr_metrics::motchallenge::{self, MotRow};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random sequence: `objects` GT tracks over `frames` frames (random walks,
/// appearing and disappearing), and a tracker output derived from it with box
/// noise, misses, id switches and false positives. Continuous coordinates, so
/// exact ties in the assignments have probability zero.
fn random_sequence(seed: u64, objects: usize, frames: u32) -> (Vec<MotRow>, Vec<MotRow>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut gt = Vec::new();
    let mut tr = Vec::new();
    let mut next_tracker_id = 500;
    for o in 0..objects {
        let (mut x, mut y) = (rng.random_range(0.0..300.0), rng.random_range(0.0..200.0));
        let (w, h) = (rng.random_range(10.0..60.0), rng.random_range(20.0..90.0));
        let (vx, vy) = (rng.random_range(-6.0..6.0), rng.random_range(-3.0..3.0));
        let first = rng.random_range(1..=frames);
        let last = rng.random_range(first..=frames);
        let mut tracker_id = next_tracker_id;
        next_tracker_id += 1;
        for t in first..=last {
            x += vx;
            y += vy;
            if rng.random::<f64>() < 0.1 {
                continue; // GT absent (occluded) this frame
            }
            gt.push(MotRow::new(t, 10 + 7 * o as i64, x, y, w, h));
            if rng.random::<f64>() < 0.15 {
                continue; // missed
            }
            if rng.random::<f64>() < 0.08 {
                tracker_id = next_tracker_id; // id switch
                next_tracker_id += 1;
            }
            let n = |rng: &mut ChaCha8Rng, s: f64| rng.random_range(-s..s);
            tr.push(MotRow {
                conf: rng.random_range(0.1..1.0),
                ..MotRow::new(
                    t,
                    tracker_id,
                    x + n(&mut rng, 4.0),
                    y + n(&mut rng, 4.0),
                    w * (1.0 + n(&mut rng, 0.15)),
                    h * (1.0 + n(&mut rng, 0.15)),
                )
            });
        }
    }
    for t in 1..=frames {
        if rng.random::<f64>() < 0.3 {
            tr.push(MotRow::new(
                t,
                next_tracker_id,
                rng.random_range(0.0..300.0),
                rng.random_range(0.0..200.0),
                rng.random_range(10.0..60.0),
                rng.random_range(20.0..90.0),
            ));
            next_tracker_id += 1;
        }
    }
    // Files list rows frame by frame.
    gt.sort_by_key(|r| r.frame);
    tr.sort_by_key(|r| r.frame);
    (gt, tr)
}

fn evaluate(gt: &[MotRow], tr: &[MotRow], frames: u32) -> MotResult {
    mot::evaluate_sequence(gt, tr, Some(frames as usize)).expect("valid rows")
}

/// Integers equal, floats within `tol`, for every metric and per-alpha value.
fn assert_close(a: &MotResult, b: &MotResult, tol: f64) -> Result<(), TestCaseError> {
    for ((name, x), (_, y)) in a.metrics().iter().zip(b.metrics().iter()) {
        if INTEGER_METRICS.contains(&name.as_str()) {
            prop_assert_eq!(x, y, "{}", name);
        } else {
            prop_assert!((x - y).abs() <= tol, "{}: {} vs {}", name, x, y);
        }
    }
    for ((name, xs), (_, ys)) in a.per_alpha().iter().zip(b.per_alpha().iter()) {
        for (x, y) in xs.iter().zip(ys) {
            prop_assert!((x - y).abs() <= tol, "per_alpha {}: {} vs {}", name, x, y);
        }
    }
    Ok(())
}

proptest! {
    // No failure persistence: a failing case is printed (with its seed) instead of
    // being written into the source tree.
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn relabelling_ids_changes_nothing(seed in any::<u64>(), objects in 1usize..7, frames in 1u32..25,
                                       gt_map in any::<u64>(), tr_map in any::<u64>()) {
        let (gt, tr) = random_sequence(seed, objects, frames);
        // Injective maps that scramble the ids' order: id -> id * odd + offset (mod 2^40), negated half the time.
        let remap = |id: i64, key: u64| {
            let v = ((id as u64).wrapping_mul(key | 1).wrapping_add(key >> 7)) & ((1 << 40) - 1);
            if key & 2 == 0 { v as i64 } else { -(v as i64) }
        };
        let gt2: Vec<MotRow> = gt.iter().map(|r| MotRow { id: remap(r.id, gt_map), ..*r }).collect();
        let tr2: Vec<MotRow> = tr.iter().map(|r| MotRow { id: remap(r.id, tr_map), ..*r }).collect();
        prop_assert_eq!(evaluate(&gt, &tr, frames), evaluate(&gt2, &tr2, frames));
    }

    #[test]
    fn tracker_equal_to_gt_scores_one(seed in any::<u64>(), objects in 1usize..7, frames in 1u32..25) {
        let (gt, _) = random_sequence(seed, objects, frames);
        prop_assume!(!gt.is_empty());
        let tr: Vec<MotRow> = gt.iter().map(|r| MotRow { id: r.id * 3 + 1000, conf: 0.5, ..*r }).collect();
        let m = evaluate(&gt, &tr, frames).metrics();
        for name in ["HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA", "OWTA", "HOTA(0)",
                     "LocA(0)", "HOTALocA(0)", "MOTA", "MOTP", "MODA", "sMOTA", "MOTAL", "CLR_Re", "CLR_Pr",
                     "CLR_F1", "MTR", "IDF1", "IDR", "IDP"] {
            prop_assert!((m[name] - 1.0).abs() < 1e-12, "{} = {}", name, m[name]);
        }
        // Not Frag: TrackEval counts a GT that leaves the ground truth and comes back
        // as a new fragment, even when tracked perfectly.
        for name in ["CLR_FN", "CLR_FP", "IDSW", "PT", "ML", "IDFN", "IDFP"] {
            prop_assert_eq!(m[name], 0.0, "{}", name);
        }
        prop_assert_eq!(m["IDTP"], gt.len() as f64);
        prop_assert_eq!(m["IDs"], m["GT_IDs"]);
    }

    #[test]
    fn line_order_is_irrelevant(seed in any::<u64>(), objects in 1usize..7, frames in 1u32..25,
                                shuffle in any::<u64>()) {
        let (gt, tr) = random_sequence(seed, objects, frames);
        let mut rng = ChaCha8Rng::seed_from_u64(shuffle);
        let mut shuffled = |rows: &[MotRow]| {
            let mut v = rows.to_vec();
            for i in (1..v.len()).rev() {
                v.swap(i, rng.random_range(0..=i));
            }
            v
        };
        let (gt2, tr2) = (shuffled(&gt), shuffled(&tr));
        // Through the text format too: files in any line order read the same.
        let gt3 = motchallenge::parse_str(&motchallenge::to_text(&gt2), "gt").unwrap();
        let tr3 = motchallenge::parse_str(&motchallenge::to_text(&tr2), "tr").unwrap();
        assert_close(&evaluate(&gt, &tr, frames), &evaluate(&gt3, &tr3, frames), 1e-9)?;
    }

    #[test]
    fn zero_marked_gt_rows_are_ignored(seed in any::<u64>(), objects in 1usize..7, frames in 1u32..25) {
        let (gt, tr) = random_sequence(seed, objects, frames);
        let mut gt2 = gt.clone();
        for (k, r) in gt.iter().enumerate().step_by(3) {
            gt2.push(MotRow { id: 90_000 + k as i64, conf: 0.0, ..*r });
        }
        prop_assert_eq!(evaluate(&gt, &tr, frames), evaluate(&gt2, &tr, frames));
    }

    #[test]
    fn combining_one_sequence_keeps_it(seed in any::<u64>(), objects in 1usize..7, frames in 1u32..25) {
        let (gt, tr) = random_sequence(seed, objects, frames);
        let r = evaluate(&gt, &tr, frames);
        // Except TrackEval's early returns, where COMBINED recomputes what eval_sequence left at 0.
        prop_assume!(!gt.is_empty() && !tr.is_empty());
        assert_close(&r, &mot::combine(std::slice::from_ref(&r)), 1e-12)?;
    }
}

#[test]
fn reader_errors_name_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("1,1,0,0,10,10,1,-1,-1,-1\n1,2,0,0,10\n", 2, "at least 6"),
        ("1,1,0,0,10,10\n2,1,0,0,10,nan\n", 2, "finite"),
        ("1,1,0,0,10,-10\n", 1, "> 0"),
        ("0,1,0,0,10,10\n", 1, ">= 1"),
        ("1,1,0,0,10,10\n1,1,5,5,10,10\n", 2, "twice in frame 1"),
        ("1,1,0,zero,10,10\n", 1, "top must be a number"),
    ];
    for (k, (text, line, what)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("case{k}.txt"));
        std::fs::write(&path, text).unwrap();
        let err = motchallenge::read_file(&path).unwrap_err().to_string();
        let at = format!("{}:{line}:", path.display());
        assert!(err.starts_with(&at), "{err} should start with {at}");
        assert!(err.contains(what), "{err} should mention {what}");
    }
    // An empty file is valid.
    let empty = dir.path().join("empty.txt");
    std::fs::write(&empty, "").unwrap();
    assert!(motchallenge::read_file(&empty).unwrap().is_empty());
}

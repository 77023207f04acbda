//! The tracking metrics against TrackEval's own numbers.
//!
//! The cases are the committed copy in `tests/data/oracle/metrics/` (the five listed in
//! [`CASES`] must be there) and, when `MOTDETR_ORACLE` names a folder, its `metrics/` too.
//! Every case folder is run (discovered, so added cases run as well); a missing folder,
//! case or expected file fails the test:
//! * a single-sequence case holds `gt.txt`, `tracker.txt`, `meta.json` and
//!   `expected.json` (`metrics` and `per_alpha` are TrackEval's COMBINED values);
//! * a multi-sequence case has `sequences` in `expected.json` and the files of
//!   each sequence in a sub-folder (`<case>/<seq>/gt.txt` + `tracker.txt`, or
//!   TrackEval's layout `<case>/gt/<seq>/gt/gt.txt` + `<case>/tracker/<seq>.txt`);
//!   the combined values and each sequence's raw values are checked.
//!
//! Every number of `metrics` and `per_alpha` is compared: integers exactly,
//! floats within 1e-9 absolute. All mismatches of all cases are reported at once.
//!
//! The per-frame identity switches (`clear::id_switches`) of every case and sequence number
//! exactly TrackEval's `IDSW`.

use std::path::{Path, PathBuf};

use motdetr_metrics::clear;
use motdetr_metrics::mot::{self, MotResult};
use motdetr_metrics::motchallenge::{self, MotRow};
use serde_json::Value;

const TOLERANCE: f64 = 1e-9;

/// The committed TrackEval cases (tests/data/oracle/README.md).
const CASES: [&str; 5] = [
    "empty_tracker",
    "fragmented",
    "id_switch",
    "occlusion_reappear",
    "perfect",
];

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A case's `meta.json`, or null when it has none.
fn read_meta(case: &Path) -> Value {
    let path = case.join("meta.json");
    if path.is_file() {
        read_json(&path)
    } else {
        Value::Null
    }
}

/// `num_frames` for a sequence from whatever the case provides: a number, or a
/// `{seq: number}` map, in `meta.json` or `expected.json`; a per-sequence
/// `meta.json` or `seqinfo.ini`.
fn num_frames(case: &Path, seq: Option<&str>, meta: &Value, expected: &Value) -> Option<usize> {
    let pick = |v: &Value| -> Option<usize> {
        match (v, seq) {
            (Value::Number(n), _) => n.as_u64().map(|n| n as usize),
            (Value::Object(m), Some(s)) => m.get(s).and_then(Value::as_u64).map(|n| n as usize),
            _ => None,
        }
    };
    if let Some(s) = seq {
        if let Some(n) = expected["sequences"][s]["num_frames"].as_u64() {
            return Some(n as usize);
        }
        for dir in [case.join(s), case.join("gt").join(s)] {
            let meta = dir.join("meta.json");
            if meta.is_file()
                && let Some(n) = read_json(&meta)["num_frames"].as_u64()
            {
                return Some(n as usize);
            }
            let ini = dir.join("seqinfo.ini");
            if ini.is_file() {
                return Some(motchallenge::read_seqinfo(&ini).unwrap().seq_length);
            }
        }
    }
    pick(&meta["num_frames"]).or_else(|| pick(&expected["num_frames"]))
}

fn sequence_files(case: &Path, seq: &str) -> (PathBuf, PathBuf) {
    let sub = case.join(seq);
    if sub.join("gt.txt").is_file() {
        return (sub.join("gt.txt"), sub.join("tracker.txt"));
    }
    let gt = case.join("gt").join(seq).join("gt").join("gt.txt");
    for tracker_dir in ["tracker", "trackers", "tr"] {
        let tr = case.join(tracker_dir).join(format!("{seq}.txt"));
        if gt.is_file() && tr.is_file() {
            return (gt, tr);
        }
    }
    panic!("{}: no files found for sequence {seq}", case.display());
}

fn evaluate(gt: &Path, tracker: &Path, n: Option<usize>) -> MotResult {
    let gt_rows: Vec<MotRow> = motchallenge::read_file(gt).unwrap();
    let tr_rows: Vec<MotRow> = motchallenge::read_file(tracker).unwrap();
    mot::evaluate_sequence(&gt_rows, &tr_rows, n).unwrap()
}

/// Compares one expected number with ours; returns a message on mismatch.
fn compare(what: &str, expected: &Value, got: Option<f64>) -> Option<String> {
    let Some(got) = got else {
        return Some(format!("{what}: missing from our result"));
    };
    if expected.is_i64() || expected.is_u64() {
        let want = expected.as_f64().unwrap();
        (got != want).then(|| format!("{what}: expected {want} (integer), got {got}"))
    } else if let Some(want) = expected.as_f64() {
        ((got - want).abs() > TOLERANCE || got.is_nan()).then(|| {
            format!(
                "{what}: expected {want:?}, got {got:?} (diff {:e})",
                got - want
            )
        })
    } else {
        Some(format!("{what}: expected value {expected} is not a number"))
    }
}

/// Checks `metrics` and `per_alpha` of `expected` against `got`; returns the number of values checked.
fn check(label: &str, expected: &Value, got: &MotResult, failures: &mut Vec<String>) -> usize {
    let metrics = got.metrics();
    let per_alpha = got.per_alpha();
    let mut checked = 0;
    let expected_metrics = expected["metrics"]
        .as_object()
        .unwrap_or_else(|| panic!("{label}: expected.json has no `metrics` object"));
    for (name, want) in expected_metrics {
        checked += 1;
        failures.extend(compare(
            &format!("{label} metrics.{name}"),
            want,
            metrics.get(name).copied(),
        ));
    }
    let expected_alpha = expected["per_alpha"]
        .as_object()
        .unwrap_or_else(|| panic!("{label}: expected.json has no `per_alpha` object"));
    for (name, want) in expected_alpha {
        let want = want
            .as_array()
            .unwrap_or_else(|| panic!("{label} per_alpha.{name}: not an array"));
        let ours = per_alpha.get(name);
        if ours.map(Vec::len) != Some(want.len()) {
            failures.push(format!(
                "{label} per_alpha.{name}: expected {} values, got {:?}",
                want.len(),
                ours.map(Vec::len)
            ));
            continue;
        }
        for (a, w) in want.iter().enumerate() {
            checked += 1;
            failures.extend(compare(
                &format!("{label} per_alpha.{name}[{a}]"),
                w,
                ours.map(|v| v[a]),
            ));
        }
    }
    checked
}

#[test]
fn every_oracle_case_matches_trackeval() {
    let oracles = motdetr_integration_tests::oracle_dirs();
    let vendored = motdetr_integration_tests::vendored_oracle_dir();
    let mut cases = Vec::new();
    for oracle in &oracles {
        let names: &[&str] = if *oracle == vendored { &CASES } else { &[] };
        cases.extend(motdetr_integration_tests::case_dirs(
            oracle,
            "metrics",
            names,
            &["expected.json"],
        ));
    }

    let mut failures = Vec::new();
    let mut checked = 0;
    for case in &cases {
        let name = case.file_name().unwrap().to_string_lossy().into_owned();
        let expected = read_json(&case.join("expected.json"));
        let meta = read_meta(case);
        let combined = if let Some(seqs) = expected["sequences"].as_object() {
            let mut results = Vec::new();
            for seq in seqs.keys() {
                let (gt, tr) = sequence_files(case, seq);
                let r = evaluate(&gt, &tr, num_frames(case, Some(seq), &meta, &expected));
                checked += check(&format!("{name}/{seq}"), &seqs[seq], &r, &mut failures);
                results.push(r);
            }
            mot::combine(&results)
        } else {
            let r = evaluate(
                &case.join("gt.txt"),
                &case.join("tracker.txt"),
                num_frames(case, None, &meta, &expected),
            );
            mot::combine(&[r])
        };
        checked += check(&name, &expected, &combined, &mut failures);
    }
    eprintln!(
        "oracle_mot: {} cases, {checked} values checked",
        cases.len()
    );
    assert!(checked > 0, "no value checked");
    assert!(
        failures.is_empty(),
        "{} mismatches:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn the_listed_id_switches_number_trackevals_idsw_in_every_case() {
    let oracles = motdetr_integration_tests::oracle_dirs();
    let vendored = motdetr_integration_tests::vendored_oracle_dir();
    let mut failures = Vec::new();
    let (mut compared, mut switches) = (0, 0);
    for oracle in &oracles {
        let names: &[&str] = if *oracle == vendored { &CASES } else { &[] };
        for case in
            motdetr_integration_tests::case_dirs(oracle, "metrics", names, &["expected.json"])
        {
            let name = case.file_name().unwrap().to_string_lossy().into_owned();
            let expected = read_json(&case.join("expected.json"));
            let meta = read_meta(&case);
            let runs: Vec<(String, PathBuf, PathBuf, &Value, Option<usize>)> =
                match expected["sequences"].as_object() {
                    Some(seqs) => seqs
                        .keys()
                        .map(|seq| {
                            let (gt, tr) = sequence_files(&case, seq);
                            let n = num_frames(&case, Some(seq), &meta, &expected);
                            (format!("{name}/{seq}"), gt, tr, &seqs[seq], n)
                        })
                        .collect(),
                    None => vec![(
                        name.clone(),
                        case.join("gt.txt"),
                        case.join("tracker.txt"),
                        &expected,
                        num_frames(&case, None, &meta, &expected),
                    )],
                };
            for (label, gt, tr, want, n) in runs {
                let gt_rows = motchallenge::read_file(&gt).unwrap();
                let tr_rows = motchallenge::read_file(&tr).unwrap();
                let listed = clear::id_switches(&gt_rows, &tr_rows, n).unwrap();
                let Some(idsw) = want["metrics"]["IDSW"].as_f64() else {
                    failures.push(format!("{label}: expected.json has no metrics.IDSW"));
                    continue;
                };
                if listed.len() as f64 != idsw {
                    failures.push(format!(
                        "{label}: {} switches listed, TrackEval's IDSW is {idsw}: {listed:?}",
                        listed.len()
                    ));
                }
                if listed.windows(2).any(|w| w[0].frame > w[1].frame) {
                    failures.push(format!("{label}: switches out of frame order: {listed:?}"));
                }
                compared += 1;
                switches += listed.len();
            }
        }
    }
    assert!(
        compared >= CASES.len(),
        "only {compared} sequences compared"
    );
    assert!(
        switches > 0,
        "no case has an identity switch: the check proves nothing"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

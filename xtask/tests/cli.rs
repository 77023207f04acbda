//! End-to-end tests of the `xtask` commands that need no model: they run the real
//! binary on the shipped samples and check outputs, errors and exit codes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("xtask binary runs")
}

fn stdout_json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "xtask failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

mod common;
use common::Tmp;

fn tmp(name: &str) -> Tmp {
    common::scratch("cli", name)
}

#[test]
fn metrics_on_the_sample_folders() {
    let out = xtask(&[
        "metrics",
        "--gt",
        "assets/sample-mot/gt",
        "--tracker",
        "assets/sample-mot/tracker",
    ]);
    let v = stdout_json(&out);
    let hota = v["combined"]["HOTA"].as_f64().unwrap();
    assert!(
        hota > 0.0 && hota < 1.0,
        "sample tracker is imperfect: HOTA {hota}"
    );
    let seqs = v["sequences"].as_object().unwrap();
    assert_eq!(seqs.len(), 2);
    for s in seqs.values() {
        assert!(s["metrics"]["MOTA"].is_number());
        assert_eq!(s["per_alpha"]["HOTA"].as_array().unwrap().len(), 19);
    }
    assert_eq!(v["per_alpha"]["alpha"].as_array().unwrap().len(), 19);
}

#[test]
fn metrics_of_ground_truth_against_itself_is_perfect() {
    let gt = "assets/sample-mot/gt/SYN-000/gt/gt.txt";
    let v = stdout_json(&xtask(&["metrics", "--gt", gt, "--tracker", gt]));
    for name in ["HOTA", "DetA", "AssA", "MOTA", "IDF1"] {
        assert_eq!(v["combined"][name].as_f64().unwrap(), 1.0, "{name}");
    }
    assert_eq!(v["combined"]["IDSW"].as_f64().unwrap(), 0.0);
}

#[test]
fn metrics_table_and_errors() {
    let out = xtask(&[
        "metrics",
        "--gt",
        "assets/sample-mot/gt",
        "--tracker",
        "assets/sample-mot/tracker",
        "--table",
    ]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("HOTA"));

    let out = xtask(&[
        "metrics",
        "--gt",
        "no/such/gt.txt",
        "--tracker",
        "no/such/tr.txt",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/gt.txt"));

    let d = tmp("badmot");
    let bad = d.join("tr.txt");
    std::fs::write(
        &bad,
        "1,1,10,10,5,5,1,-1,-1,-1\n2,1,10,10,NaN,5,1,-1,-1,-1\n",
    )
    .unwrap();
    let gt = "assets/sample-mot/gt/SYN-000/gt/gt.txt";
    let out = xtask(&["metrics", "--gt", gt, "--tracker", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("tr.txt") && err.contains('2'),
        "error names file and line: {err}"
    );
}

#[test]
fn cocoeval_on_a_reference_case() {
    let case = Path::new("tests/data/coco/crowd_multi_category");
    let out = xtask(&[
        "cocoeval",
        "--gt",
        case.join("gt.json").to_str().unwrap(),
        "--dets",
        case.join("detections.json").to_str().unwrap(),
    ]);
    let v = stdout_json(&out);
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join(case).join("expected.json")).unwrap(),
    )
    .unwrap();
    for (k, want) in expected["metrics"].as_object().unwrap() {
        let got = v[k].as_f64().unwrap_or_else(|| panic!("{k} missing"));
        assert!(
            (got - want.as_f64().unwrap()).abs() < 1e-9,
            "{k}: {got} vs {want}"
        );
    }
}

#[test]
fn track_writes_mot_rows_and_a_map_for_every_tracker() {
    for tracker in ["motdetr", "hybrid", "sort", "position3d"] {
        let d = tmp(tracker);
        let out = xtask(&[
            "track",
            "--detections",
            "assets/sample-detections.jsonl",
            "--tracker",
            tracker,
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{tracker}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let rows = std::fs::read_to_string(d.join("tracker.txt")).unwrap();
        assert!(!rows.is_empty(), "{tracker}: no rows");
        for line in rows.lines() {
            let cols: Vec<&str> = line.split(',').collect();
            assert_eq!(cols.len(), 10, "{tracker}: MOTChallenge row {line}");
            assert!(cols[0].parse::<u32>().unwrap() >= 1);
        }
        let map: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("map.json")).unwrap()).unwrap();
        assert!(
            map.to_string().contains("position"),
            "{tracker}: map has positions"
        );
        let ply = std::fs::read(d.join("map.ply")).unwrap();
        assert!(ply.starts_with(b"ply"), "{tracker}: PLY header");
        // No temporary files left behind.
        for e in std::fs::read_dir(&d).unwrap() {
            let name = e.unwrap().file_name().into_string().unwrap();
            assert!(!name.ends_with(".tmp"), "{tracker}: leftover {name}");
        }
    }
}

/// `track --tracker jde` with FairMOT's video rules lifted (`--jde-activate-at-birth
/// --jde-motion appearance-only`): the sample's views are far apart, so the published rules
/// report only the first frame's tracks and the lifted ones report more rows.
#[test]
fn track_jde_flags_lift_the_video_rules() {
    let rows = |name: &str, extra: &[&str]| {
        let d = tmp(name);
        let mut args = vec![
            "track",
            "--detections",
            "assets/sample-detections.jsonl",
            "--tracker",
            "jde",
            "--out",
            d.to_str().unwrap(),
        ];
        args.extend(extra);
        let out = xtask(&args);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read_to_string(d.join("tracker.txt"))
            .unwrap()
            .lines()
            .count()
    };
    let published = rows("jde-published", &[]);
    let lifted = rows(
        "jde-lifted",
        &["--jde-activate-at-birth", "--jde-motion", "appearance-only"],
    );
    assert!(
        lifted > published,
        "{lifted} rows lifted, {published} published"
    );
    let bad = xtask(&[
        "track",
        "--detections",
        "assets/sample-detections.jsonl",
        "--tracker",
        "jde",
        "--jde-motion",
        "none",
        "--out",
        tmp("jde-bad").to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--jde-motion"));
}

/// `track --map-min-hits N`: map_eval.json scores exactly the objects of map.json with at
/// least N hits and a position (map.json keeps them all); 0 exits 2 naming the flag.
#[test]
fn track_map_min_hits_scores_the_objects_seen_often_enough() {
    let d = tmp("track-min-hits");
    let truth = d.join("truth.json");
    std::fs::write(&truth, "[[0.0, 0.0, 1.0]]").unwrap();
    let run = |n: &str| {
        let o = d.join(format!("min-{n}"));
        let out = xtask(&[
            "track",
            "--detections",
            "assets/sample-detections.jsonl",
            "--tracker",
            "motdetr",
            "--truth",
            truth.to_str().unwrap(),
            "--map-min-hits",
            n,
            "--out",
            o.to_str().unwrap(),
        ]);
        (out, o)
    };
    let mut estimated = Vec::new();
    for n in [1u64, 2, 5] {
        let (out, o) = run(&n.to_string());
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let read = |f: &str| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(o.join(f)).unwrap()).unwrap()
        };
        let map = read("map.json");
        let expected = map["objects"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|o| o["hits"].as_u64().unwrap() >= n && !o["position"].is_null())
            .count();
        let e = read("map_eval.json")["estimated"].as_u64().unwrap() as usize;
        assert_eq!(e, expected, "--map-min-hits {n}");
        estimated.push(e);
    }
    assert!(
        estimated[0] > estimated[2],
        "{estimated:?}: some objects have fewer than 5 hits"
    );
    let (out, _) = run("0");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--map-min-hits"));
}

#[test]
fn track_rejects_a_malformed_line_with_its_number() {
    let d = tmp("badjsonl");
    let f = d.join("dets.jsonl");
    std::fs::write(
        &f,
        "{\"frame\": 1, \"bbox\": [1, 2, 3, 4], \"score\": 0.9, \"embedding\": [1.0, 0.0]}\n{\"frame\": 2, \"bbox\": [1, 2, 3]}\n",
    )
    .unwrap();
    let out = xtask(&[
        "track",
        "--detections",
        f.to_str().unwrap(),
        "--out",
        d.join("o").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("line 2") || err.contains(":2"),
        "names line 2: {err}"
    );
    assert!(!d.join("o/tracker.txt").exists());
}

/// `track --out` never replaces an earlier run's outputs without `--overwrite` (refused
/// before any work, the files untouched), leaves other files alone, removes the `.tmp`
/// files a killed run left, and with `--overwrite` drops a stale map_eval.json that the new
/// run (without `--truth`) would not rewrite.
#[test]
fn track_refuses_to_overwrite_without_the_flag() {
    let d = tmp("track-overwrite");
    let o = d.join("out");
    let truth = d.join("truth.json");
    std::fs::write(&truth, "[[0.0, 0.0, 1.0]]").unwrap();
    let track = |extra: &[&str]| {
        let mut a = vec![
            "track",
            "--detections",
            "assets/sample-detections.jsonl",
            "--out",
            o.to_str().unwrap(),
        ];
        a.extend(extra);
        xtask(&a)
    };
    let first = track(&["--truth", truth.to_str().unwrap()]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    std::fs::write(o.join("notes.txt"), b"mine").unwrap();
    let before = std::fs::read(o.join("tracker.txt")).unwrap();
    // A second run with another tracker: refused, naming the flag and the files.
    let out = track(&["--tracker", "sort"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--overwrite") && err.contains("tracker.txt") && err.contains("map_eval.json"),
        "{err}"
    );
    assert_eq!(std::fs::read(o.join("tracker.txt")).unwrap(), before);
    // A killed run's partial file is removed; --overwrite replaces the set.
    std::fs::write(o.join("tracker.txt.tmp"), b"1,1,").unwrap();
    let out = track(&["--tracker", "sort", "--overwrite"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("removed the earlier run's"));
    assert_ne!(std::fs::read(o.join("tracker.txt")).unwrap(), before);
    assert!(!o.join("map_eval.json").exists());
    assert!(!o.join("tracker.txt.tmp").exists());
    assert_eq!(std::fs::read(o.join("notes.txt")).unwrap(), b"mine");
    let map: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(o.join("map.json")).unwrap()).unwrap();
    assert_eq!(map["tracker"], "sort", "{map}");
    // A plain file as --out.
    let out = xtask(&[
        "track",
        "--detections",
        "assets/sample-detections.jsonl",
        "--out",
        truth.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a folder"));
}

/// A huge frame number, `seqLength` or `--num-frames` is an error naming its file and line
/// (or the flag), exit 2, before anything is allocated per frame; not an abort. `track`
/// refuses a detection at frame 1e9 the same way instead of stepping a billion frames.
#[test]
fn huge_frame_numbers_are_refused_naming_file_line_or_flag() {
    let d = tmp("huge-frames");
    let gt = "assets/sample-mot/gt/SYN-000/gt/gt.txt";
    let tr = d.join("tr.txt");
    std::fs::write(
        &tr,
        "1,1,10,10,5,5,1,-1,-1,-1\n1000000000,1,10,10,5,5,1,-1,-1,-1\n",
    )
    .unwrap();
    let out = xtask(&["metrics", "--gt", gt, "--tracker", tr.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("{}:2:", tr.display())) && err.contains("above the largest"),
        "{err}"
    );
    let out = xtask(&[
        "metrics",
        "--gt",
        gt,
        "--tracker",
        gt,
        "--num-frames",
        "1000000000",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--num-frames 1000000000"));
    // seqinfo.ini in a folder layout.
    let gt_dir = d.join("gt");
    let seq = gt_dir.join("SYN-000");
    std::fs::create_dir_all(seq.join("gt")).unwrap();
    std::fs::copy(root().join(gt), seq.join("gt/gt.txt")).unwrap();
    std::fs::write(
        seq.join("seqinfo.ini"),
        "[Sequence]\nname=SYN-000\nseqLength=1000000000\n",
    )
    .unwrap();
    let tr_dir = d.join("tracker");
    std::fs::create_dir_all(&tr_dir).unwrap();
    std::fs::copy(root().join(gt), tr_dir.join("SYN-000.txt")).unwrap();
    let out = xtask(&[
        "metrics",
        "--gt",
        gt_dir.to_str().unwrap(),
        "--tracker",
        tr_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("seqinfo.ini") && err.contains("line 3") && err.contains("seqLength"),
        "{err}"
    );

    let dets = d.join("dets.jsonl");
    std::fs::write(
        &dets,
        "{\"frame\": 1, \"bbox\": [1, 2, 3, 4], \"score\": 0.9, \"embedding\": [1.0, 0.0]}\n\
         {\"frame\": 1000000000, \"bbox\": [1, 2, 3, 4], \"score\": 0.9, \"embedding\": [1.0, 0.0]}\n",
    )
    .unwrap();
    let out = xtask(&[
        "track",
        "--detections",
        dets.to_str().unwrap(),
        "--out",
        d.join("out").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("dets.jsonl") && err.contains("line 2"),
        "{err}"
    );
    assert!(!d.join("out").exists(), "nothing is written");
}

/// A tracker file that names no ground-truth sequence is not scored (as in TrackEval), and
/// `metrics` says so on stderr instead of passing over it in silence.
#[test]
fn metrics_warns_of_tracker_files_without_a_sequence() {
    let d = tmp("stray-tracker");
    let tr = d.join("tracker");
    std::fs::create_dir_all(&tr).unwrap();
    for e in std::fs::read_dir(root().join("assets/sample-mot/tracker")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, tr.join(p.file_name().unwrap())).unwrap();
    }
    std::fs::copy(tr.join("SYN-000.txt"), tr.join("SYN-0000.txt")).unwrap();
    let out = xtask(&[
        "metrics",
        "--gt",
        "assets/sample-mot/gt",
        "--tracker",
        tr.to_str().unwrap(),
    ]);
    let v = stdout_json(&out);
    assert_eq!(v["sequences"].as_object().unwrap().len(), 2);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("warning") && err.contains("SYN-0000.txt") && err.contains("not scored"),
        "{err}"
    );
}

/// Error texts say each thing once (a library error that already ends with its cause is
/// not followed by the cause again) and name flags as typed.
#[test]
fn errors_say_each_thing_once_and_name_flags() {
    let d = tmp("messages");
    let bad = d.join("bad.txt");
    std::fs::write(&bad, "1,1,0,0,1,abc\n").unwrap();
    let out = xtask(&[
        "metrics",
        "--gt",
        bad.to_str().unwrap(),
        "--tracker",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("height must be a number").count(), 1, "{err}");
    // generate into a non-empty folder names --overwrite.
    std::fs::write(d.join("keep.txt"), b"mine").unwrap();
    let out = xtask(&[
        "generate",
        "--plants",
        "1",
        "--views",
        "1",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--overwrite"), "{err}");
    assert_eq!(std::fs::read(d.join("keep.txt")).unwrap(), b"mine");
    // --overwrite replaces only an earlier dataset: this folder (like `--out .`) is refused.
    let out = xtask(&[
        "generate",
        "--plants",
        "1",
        "--views",
        "1",
        "--overwrite",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not a dataset"), "{err}");
    assert_eq!(std::fs::read(d.join("keep.txt")).unwrap(), b"mine");
    assert_eq!(
        std::fs::read_dir(&*d).unwrap().count(),
        2,
        "bad.txt and keep.txt only"
    );
    // An image size whose buffers cannot exist is refused, naming the flags, instead of
    // aborting on allocation.
    let huge = d.join("huge");
    let out = xtask(&[
        "generate",
        "--plants",
        "1",
        "--views",
        "1",
        "--width",
        "100000000",
        "--height",
        "100000",
        "--out",
        huge.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--width") && err.contains("pixels"), "{err}");
    assert!(!huge.exists());
    // So is a view count past the bound, or one whose product wraps: named by flag, before
    // the folder exists.
    for (plants, views, flags) in [
        ("1", "10000001", "--views:"),
        ("100000", "1000", "--plants x --views:"),
        ("2", &*usize::MAX.to_string(), "--views:"),
        ("9223372036854775807", "3", "--plants x --views:"),
    ] {
        let out = xtask(&[
            "generate",
            "--plants",
            plants,
            "--views",
            views,
            "--out",
            huge.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(flags) && err.contains("10000000"), "{err}");
        assert!(!huge.exists());
    }
    // --threads 0 is refused, not run on one thread in silence.
    let out = xtask(&[
        "generate",
        "--plants",
        "1",
        "--views",
        "1",
        "--threads",
        "0",
        "--out",
        huge.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--threads 0"), "{err}");
    assert!(!huge.exists());
    // More background plants than fit around a plant are refused, not silently fewer.
    let out = xtask(&[
        "generate",
        "--plants",
        "1",
        "--views",
        "1",
        "--background-plants",
        "21",
        "--out",
        huge.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--background-plants: 21 is more than the 20"),
        "{err}"
    );
    assert!(!huge.exists());
}

/// `generate --grid-lateral --grid-height`: every robot-grid camera of the plant frame lies in
/// the ranges, its corners reached; a reversed or one-number range, or the flags without
/// `--camera robot`, exit 2 naming the flag and write nothing.
#[test]
fn generate_grid_ranges_shape_the_robot_grid() {
    let d = tmp("generate-grid");
    let data = d.join("data");
    let args = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "generate",
            "--plants",
            "1",
            "--views",
            "18",
            "--width",
            "48",
            "--height",
            "32",
            "--test-plants",
            "1",
            "--no-pcd",
            "--background-plants",
            "0",
            "--frame",
            "plant",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        xtask(&a)
    };
    let grid = ["--grid-lateral", "-0.05,0.05", "--grid-height", "0.8,0.9"];
    let mut with_camera = vec!["--camera", "robot"];
    with_camera.extend_from_slice(&grid);
    let out = args(&data, &with_camera);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (mut zs, mut laterals) = (Vec::new(), Vec::new());
    for e in std::fs::read_dir(data.join("cameras")).unwrap() {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap();
        let t: Vec<f64> = v["pose"]["translation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        zs.push(t[2]);
        // The grid plane is perpendicular to the azimuth's direction; its lateral
        // coordinate is the camera's distance from the stem's vertical plane through it,
        // which at 0.4 / 0.6 m plane distance is what is left of the horizontal range.
        let horizontal = (t[0] * t[0] + t[1] * t[1]).sqrt();
        let plane = [0.4f64, 0.6]
            .into_iter()
            .min_by(|a, b| (horizontal - a).abs().total_cmp(&(horizontal - b).abs()))
            .unwrap();
        laterals.push((horizontal * horizontal - plane * plane).max(0.0).sqrt());
    }
    assert_eq!(zs.len(), 18);
    let (lo, hi) = zs
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &z| (l.min(z), h.max(z)));
    assert!(
        (lo - 0.8).abs() < 1e-9 && (hi - 0.9).abs() < 1e-9,
        "heights {lo}..{hi}"
    );
    let widest = laterals.iter().cloned().fold(0.0, f64::max);
    assert!((widest - 0.05).abs() < 1e-9, "lateral reach {widest}");

    for (name, extra) in [
        (
            "reversed",
            vec!["--camera", "robot", "--grid-height", "0.9,0.8"],
        ),
        (
            "one number",
            vec!["--camera", "robot", "--grid-lateral", "0.1"],
        ),
        (
            "not a number",
            vec!["--camera", "robot", "--grid-lateral", "a,0.1"],
        ),
        ("random views", vec!["--grid-height", "0.8,0.9"]),
    ] {
        let out_dir = d.join(name.replace(' ', "-"));
        let out = args(&out_dir, &extra);
        assert_eq!(out.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--grid-"), "{name}: {err}");
        assert!(
            !out_dir.join("dataset.json").exists(),
            "{name}: wrote a dataset"
        );
    }
}

/// A dataset of one test plant, 3 views of `width` x `height`, no PCD, no background.
fn one_test_plant(data: &Path, width: &str, height: &str) {
    let generated = xtask(&[
        "generate",
        "--plants",
        "1",
        "--views",
        "3",
        "--out",
        data.to_str().unwrap(),
        "--width",
        width,
        "--height",
        height,
        "--test-plants",
        "1",
        "--no-pcd",
        "--background-plants",
        "0",
    ]);
    assert!(
        generated.status.success(),
        "{}",
        String::from_utf8_lossy(&generated.stderr)
    );
}

/// `sequences --out` replaces an earlier run's benchmark folders only with `--overwrite`,
/// and then whole: a rerun with another dataset leaves none of the earlier sequences.
#[test]
fn sequences_refuses_to_overwrite_without_the_flag() {
    let d = tmp("sequences-overwrite");
    let data = d.join("data");
    one_test_plant(&data, "48", "32");
    let out = d.join("seq");
    let run = |extra: &[&str]| {
        let mut a = vec![
            "sequences",
            "--data",
            data.to_str().unwrap(),
            "--experiment",
            "synthetic-random",
            "--reps",
            "1",
            "--len",
            "3",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend(extra);
        xtask(&a)
    };
    let first = run(&[]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let index = out.join("synthetic-random.json");
    let before = std::fs::read(&index).unwrap();
    let again = run(&["--seed", "9"]);
    assert_eq!(again.status.code(), Some(2));
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("--overwrite") && err.contains("synthetic-random.json"),
        "{err}"
    );
    assert_eq!(std::fs::read(&index).unwrap(), before);
    let forced = run(&["--seed", "9", "--overwrite"]);
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    assert_ne!(std::fs::read(&index).unwrap(), before);
    // Another dataset (two test plants) and back (one): with --overwrite the benchmark's
    // sequences are the new dataset's only, no earlier one stays for `metrics` to score.
    let two = d.join("two");
    let generated = xtask(&[
        "generate",
        "--plants",
        "2",
        "--views",
        "3",
        "--test-plants",
        "2",
        "--width",
        "48",
        "--height",
        "32",
        "--no-pcd",
        "--background-plants",
        "0",
        "--out",
        two.to_str().unwrap(),
    ]);
    assert!(
        generated.status.success(),
        "{}",
        String::from_utf8_lossy(&generated.stderr)
    );
    let gt_names = || -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(out.join("synthetic-random-r1/gt"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    for (dataset, want) in [
        (&two, &["plant_000", "plant_001"][..]),
        (&data, &["plant_000"][..]),
    ] {
        let mut a = vec!["sequences", "--data", dataset.to_str().unwrap()];
        a.extend([
            "--experiment",
            "synthetic-random",
            "--reps",
            "1",
            "--len",
            "3",
            "--overwrite",
            "--out",
            out.to_str().unwrap(),
        ]);
        let rerun = xtask(&a);
        assert!(
            rerun.status.success(),
            "{}",
            String::from_utf8_lossy(&rerun.stderr)
        );
        assert_eq!(gt_names(), want);
    }
    // A repetition count beyond the limit is refused, naming the flag, before any work.
    let many = d.join("many");
    let huge = xtask(&[
        "sequences",
        "--data",
        data.to_str().unwrap(),
        "--experiment",
        "synthetic-random",
        "--reps",
        "100000000",
        "--len",
        "3",
        "--out",
        many.to_str().unwrap(),
    ]);
    assert_eq!(huge.status.code(), Some(2));
    let err = String::from_utf8_lossy(&huge.stderr);
    assert!(err.contains("--reps 100000000"), "{err}");
    assert!(!many.exists());
}

#[test]
fn bench_render_writes_only_into_its_own_scratch_folder() {
    let dir = tmp("bench-render");
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "bench-render",
            "--views",
            "1",
            "--reps",
            "1",
            "--width",
            "32",
            "--height",
            "24",
            "--background-plants",
            "0",
            // No Open3D here: its rows are skipped, the synth rows and the scratch files stay.
            "--python",
            "motdetr-no-such-python",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        xtask(&args)
    };
    let marker = ".motdetr-bench-render";
    // A user's folder: refused, naming the flag, and left exactly as it was.
    let user = dir.join("user");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("keep.txt"), b"mine").unwrap();
    let out = run(&user, &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--overwrite") && err.contains("--out"),
        "{err}"
    );
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&user), ["keep.txt"]);
    // A new folder becomes bench-render's (marked) and is reused by the next run.
    let own = dir.join("own");
    for _ in 0..2 {
        let out = run(&own, &[]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(own.join(marker).is_file());
    }
    // With --overwrite the user's folder is written into, its own file kept, and it is not
    // marked as bench-render's.
    let out = run(&user, &["--overwrite"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read(user.join("keep.txt")).unwrap(), b"mine");
    assert!(!user.join(marker).exists());
    assert!(names(&user).len() > 1, "{:?}", names(&user));
    // Images past the dataset's pixel bound (100000 x 100000 would take 70 GB) and more
    // views than the kept depth maps may hold are refused naming the flags, before the
    // scratch folder exists.
    let fresh = dir.join("fresh");
    for (size, views, flags) in [
        (["100000", "100000"], "1", "--width x --height:"),
        (["960", "540"], "100000", "--views:"),
        (["0", "540"], "1", "--width must be at least 1"),
    ] {
        let out = xtask(&[
            "bench-render",
            "--width",
            size[0],
            "--height",
            size[1],
            "--views",
            views,
            "--out",
            fresh.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(flags), "{err}");
        assert!(!fresh.exists(), "{err}");
    }
}

#[test]
fn cocoeval_scores_a_per_view_detections_file_on_its_dataset() {
    let d = tmp("cocoeval-data");
    let data = d.join("data");
    one_test_plant(&data, "96", "64");
    let dets = d.join("gt.json");
    let made = xtask(&[
        "gt-detections",
        "--data",
        data.to_str().unwrap(),
        "--out",
        dets.to_str().unwrap(),
    ]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let args = |split: &str| {
        xtask(&[
            "cocoeval",
            "--data",
            data.to_str().unwrap(),
            "--detections",
            dets.to_str().unwrap(),
            "--split",
            split,
        ])
    };
    let v = stdout_json(&args("test"));
    assert_eq!(v["AP"], 1.0, "{v}");
    // No view of that split: refused, naming it.
    let out = args("train");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("train split"));
    // --data without --detections is a usage error.
    let out = xtask(&["cocoeval", "--data", data.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
}

/// `track --rerun`: without the `rerun` feature refused before any work, saying how to build
/// it; with it, the recording is written beside the outputs (a missing folder refused first).
#[test]
fn track_rerun_needs_the_feature_or_writes_a_recording() {
    let d = tmp("track-rerun");
    let o = d.join("out");
    let rrd = d.join("run.rrd");
    let track = |rrd: &Path| {
        xtask(&[
            "track",
            "--detections",
            "assets/sample-detections.jsonl",
            "--out",
            o.to_str().unwrap(),
            "--rerun",
            rrd.to_str().unwrap(),
        ])
    };
    let missing = track(&d.join("nope/run.rrd"));
    assert_eq!(missing.status.code(), Some(2));
    let err = String::from_utf8_lossy(&missing.stderr);
    if cfg!(feature = "rerun") {
        assert!(
            err.contains("nope") && err.contains("does not exist"),
            "{err}"
        );
    } else {
        assert!(err.contains("--features rerun"), "{err}");
    }
    assert!(!o.exists(), "refused before any work");
    let out = track(&rrd);
    if cfg!(feature = "rerun") {
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(rrd.is_file() && o.join("tracker.txt").is_file());
        assert!(String::from_utf8_lossy(&out.stdout).contains("rerun "));
    } else {
        assert_eq!(out.status.code(), Some(2));
        assert!(!rrd.exists() && !o.exists());
    }
}

//! End-to-end tests of `cargo xtask eval` on tiny generated datasets, with detections
//! made from the ground truth: perfect boxes, one-hot-ish embeddings per tomato, true 3D
//! centres. The paper's tracker must then score HOTA ~ 1, and a deliberately confused
//! 2D detection set must score worse and land in a worse letter group.

use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn xtask<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("xtask binary runs")
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "xtask failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

mod common;
use common::Tmp;

fn tmp(name: &str) -> Tmp {
    common::scratch("eval-cli", name)
}

/// A one-plant dataset whose plant is the test plant, 16 views of 160 x 90, in a fresh
/// folder of this process under the target directory's scratch folder (shared by the tests
/// of this binary, read only; the statics holding it are never dropped, so it stays there).
fn generate(camera: &str) -> PathBuf {
    let dir = tempfile::Builder::new()
        .prefix(&format!("motdetr-eval-cli-data-{camera}-"))
        .tempdir_in(env!("CARGO_TARGET_TMPDIR"))
        .unwrap()
        .keep();
    ok(&xtask(&[
        "generate",
        "--plants",
        "1",
        "--test-plants",
        "1",
        "--views",
        "16",
        "--camera",
        camera,
        "--width",
        "160",
        "--height",
        "90",
        "--background-plants",
        "0",
        "--no-pcd",
        "--seed",
        "3",
        "--out",
        dir.to_str().unwrap(),
    ]));
    dir
}

/// Robot-path views: pools for Real-Sort and Real-Random.
fn robot_data() -> &'static Path {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| generate("robot"))
}

/// Random 5-DoF views: the pool for Synthetic-Random.
fn random_data() -> &'static Path {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| generate("random"))
}

/// A small deterministic generator for the embedding noise.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) - 0.5
    }
}

/// Detections from the ground truth. `classes`: embeddings are one-hot of
/// `track_id % classes` (all ids distinct when `classes` exceeds them; a small number
/// makes tomatoes look alike); `positions`: the true centres, or null.
fn gt_detections(data: &Path, model: &str, input: &str, classes: i64, positions: bool) -> Value {
    let coco: Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("annotations.json")).unwrap())
            .unwrap();
    let mut by_image: BTreeMap<u64, Vec<Value>> = BTreeMap::new();
    let mut rng = Lcg(7);
    for a in coco["annotations"].as_array().unwrap() {
        let bbox: Vec<f64> = serde_json::from_value(a["bbox"].clone()).unwrap();
        if a["category_id"] != 1 || bbox[2] <= 0.0 || bbox[3] <= 0.0 {
            continue;
        }
        let id = a["track_id"].as_i64().unwrap();
        let mut embedding: Vec<f32> = (0..classes).map(|_| 0.01 * rng.next()).collect();
        embedding[(id % classes) as usize] += 1.0;
        by_image
            .entry(a["image_id"].as_u64().unwrap())
            .or_default()
            .push(json!({
                "bbox": bbox,
                "score": 0.9,
                "embedding": embedding,
                "position": if positions { a["center_3d"].clone() } else { Value::Null },
            }));
    }
    let mut views = serde_json::Map::new();
    for im in coco["images"].as_array().unwrap() {
        let stem = Path::new(im["file_name"].as_str().unwrap())
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let dets = by_image
            .remove(&im["id"].as_u64().unwrap())
            .unwrap_or_default();
        views.insert(stem, Value::Array(dets));
    }
    json!({"model": model, "input": input, "dataset": data.display().to_string(), "views": views})
}

fn write_json(path: &Path, v: &Value) {
    std::fs::write(path, serde_json::to_string(v).unwrap()).unwrap();
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn method<'a>(metrics: &'a Value, name: &str) -> &'a Value {
    metrics["methods"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["method"] == name)
        .unwrap_or_else(|| panic!("no method {name} in {metrics}"))
}

/// The CSV as rows of (column name -> cell).
fn csv_rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

/// Runs `eval` on Real-Random into `out`; returns repetition 1's `metrics.json` and `eval.json`.
fn real_random_r1(dets: &str, data: &Path, out: &Path, extra: &[&str]) -> (Value, Value) {
    ok(&xtask(&eval_args(dets, data, "real-random", out, extra)));
    (
        read_json(&out.join("real-random-r1/metrics.json")),
        read_json(&out.join("eval.json")),
    )
}

/// `eval` with `--flag=value` on these detections exits 2 and its error names the flag.
fn assert_eval_refuses(
    dets: &str,
    data: &Path,
    experiment: &str,
    dir: &Path,
    flag: &str,
    value: &str,
) {
    let arg = format!("{flag}={value}");
    let out = xtask(&eval_args(
        dets,
        data,
        experiment,
        &dir.join("bad"),
        &[&arg],
    ));
    assert_eq!(out.status.code(), Some(2), "{arg}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(flag), "{arg}: {err}");
}

/// `set` plus a view the dataset lacks, written to `dir`: the command `args(file)` exits 2
/// and names that view.
fn assert_refuses_foreign_view(dir: &Path, set: &Value, args: impl Fn(&str) -> Vec<String>) {
    let mut foreign = set.clone();
    foreign["views"]
        .as_object_mut()
        .unwrap()
        .insert("no_such_view".into(), json!([]));
    let path = dir.join("foreign.json");
    write_json(&path, &foreign);
    let out = xtask(&args(path.to_str().unwrap()));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no_such_view"));
}

fn eval_args(dets: &str, data: &Path, experiment: &str, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = [
        "eval",
        "--detections",
        dets,
        "--data",
        data.to_str().unwrap(),
        "--experiment",
        experiment,
        "--reps",
        "3",
        "--len",
        "6",
        "--seed",
        "11",
        "--out",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

#[test]
fn perfect_detections_score_hota_one_and_tables_have_letters() {
    let data = robot_data();
    let dir = tmp("perfect");
    let d3 = dir.join("det3d.json");
    let d2 = dir.join("det2d.json");
    write_json(&d3, &gt_detections(data, "gt-3d", "3d", 1000, true));
    // Two embedding classes: many tomatoes look identical to the 2D tracker.
    write_json(&d2, &gt_detections(data, "gt-2d", "2d", 2, false));
    let out = dir.join("out");
    let dets = format!("{},{}", d3.display(), d2.display());
    let run = xtask(&eval_args(&dets, data, "all", &out, &[]));
    ok(&run);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("synthetic-random") && stderr.contains("skipped"),
        "{stderr}"
    );

    let (m3, m2) = ("MOT-DETR-3D (gt-3d)", "MOT-DETR-2D (gt-2d)");
    for experiment in ["real-sort", "real-random"] {
        for k in 1..=3 {
            let bench = out.join(format!("{experiment}-r{k}"));
            let metrics = read_json(&bench.join("metrics.json"));
            let perfect = method(&metrics, m3);
            let c = &perfect["combined"];
            for key in ["HOTA", "DetA", "AssA", "LocA", "MOTA", "IDF1"] {
                let v = c[key].as_f64().unwrap();
                assert!(v > 0.999, "{experiment} r{k} {key} = {v}");
            }
            assert_eq!(c["IDSW"], 0.0);
            assert_eq!(perfect["hota_per_alpha"].as_array().unwrap().len(), 19);
            // Exact positions: the map sits on the true centres and counts right.
            let map = &perfect["map"];
            assert!(map["mean_error_m"].as_f64().unwrap() < 1e-6, "{map}");
            assert_eq!(map["abs_count_error"], 0.0);
            assert_eq!(map["missed"], 0);
            // The confused 2D set: worse association, no map.
            let confused = method(&metrics, m2);
            assert!(confused["combined"]["AssA"].as_f64().unwrap() < 0.9);
            assert!(confused["combined"]["DetA"].as_f64().unwrap() > 0.999);
            assert!(confused["map"]["mean_error_m"].is_null());
            // Baselines run on the 3D set and wrote TrackEval files.
            for slug in [
                "motdetr-3d-gt-3d",
                "motdetr-2d-gt-2d",
                "hybrid-gt-3d",
                "sort-gt-3d",
                "position3d-gt-3d",
            ] {
                let files = std::fs::read_dir(bench.join("trackers").join(slug).join("data"))
                    .unwrap()
                    .count();
                assert_eq!(files, 2, "{slug}: one file per pool");
            }
            assert!(bench.join("gt").is_dir() && bench.join("sequences.json").is_file());
        }
    }

    // The written folders score the same with `xtask metrics` (TrackEval's layout).
    let bench = out.join("real-random-r2");
    let m = xtask(&[
        "metrics",
        "--gt",
        bench.join("gt").to_str().unwrap(),
        "--tracker",
        bench
            .join("trackers/motdetr-2d-gt-2d/data")
            .to_str()
            .unwrap(),
    ]);
    ok(&m);
    let from_files: Value = serde_json::from_slice(&m.stdout).unwrap();
    let metrics = read_json(&bench.join("metrics.json"));
    for key in ["HOTA", "AssA", "MOTA", "IDSW"] {
        assert_eq!(
            from_files["combined"][key].as_f64(),
            method(&metrics, m2)["combined"][key].as_f64(),
            "{key}"
        );
    }

    // Table 3: the perfect tracker is in group `a` and the confused one is not.
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(
        md.contains("| real-sort | MOT-DETR-3D (gt-3d) | 100.00 (a) |"),
        "{md}"
    );
    let rows = csv_rows(&out.join("table.csv"));
    assert_eq!(rows.len(), 2 * 5, "2 experiments x 5 methods");
    for r in rows.iter().filter(|r| r["method"] == m3) {
        assert_eq!(r["HOTA_group"], "a");
        assert_eq!(r["reps"], "3");
        assert!((r["HOTA"].parse::<f64>().unwrap() - 100.0).abs() < 1e-6);
    }
    for r in rows.iter().filter(|r| r["method"] == m2) {
        assert!(!r["AssA_group"].contains('a'), "{r:?}");
        assert!(r["AssA"].parse::<f64>().unwrap() < 90.0);
        assert_eq!(r["map_error_m"], "", "no map without positions");
    }
    let alpha = read_json(&out.join("hota_alpha.json"));
    assert_eq!(alpha["alpha"].as_array().unwrap().len(), 19);
    let curve = alpha["experiments"]["real-sort"][m3].as_array().unwrap();
    assert!(curve.iter().all(|v| v.as_f64().unwrap() > 0.999));
    assert!(!out.join("pose_noise.md").exists());
}

/// Every file under `dir`, relative path -> bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn same_seed_same_outputs_and_pose_noise_moves_the_map() {
    let data = random_data();
    let dir = tmp("noise");
    let d3 = dir.join("detections.json");
    write_json(&d3, &gt_detections(data, "gt", "3d", 1000, true));
    let dets = d3.to_str().unwrap();
    let noise = ["--pose-noise", "0.01,0.05"];
    let (a, b) = (dir.join("a"), dir.join("b"));
    ok(&xtask(&eval_args(
        dets,
        data,
        "synthetic-random",
        &a,
        &noise,
    )));
    ok(&xtask(&eval_args(
        dets,
        data,
        "synthetic-random",
        &b,
        &noise,
    )));
    let (ta, tb) = (tree(&a), tree(&b));
    assert!(ta.len() > 20, "{:?}", ta.keys().collect::<Vec<_>>());
    assert_eq!(ta.keys().collect::<Vec<_>>(), tb.keys().collect::<Vec<_>>());
    for (k, v) in &ta {
        assert!(
            tb[k] == *v,
            "{} differs between two runs with one seed",
            k.display()
        );
    }
    assert!(ta.contains_key(Path::new(
        "pose-noise-0.05/synthetic-random-r3/metrics.json"
    )));

    // Another seed draws other sequences.
    let c = dir.join("c");
    let mut args = eval_args(dets, data, "synthetic-random", &c, &[]);
    let s = args.iter().position(|a| a == "--seed").unwrap();
    args[s + 1] = "12".into();
    ok(&xtask(&args));
    let seqs = Path::new("synthetic-random-r1/sequences.json");
    assert_ne!(ta[seqs], std::fs::read(c.join(seqs)).unwrap());

    // Table 6: the appearance tracker is untouched, the maps move with the noise.
    let rows = csv_rows(&a.join("pose_noise.csv"));
    assert_eq!(rows.len(), 4 * 2, "4 methods x 2 levels");
    let row = |m: &str, t: &str| {
        rows.iter()
            .find(|r| r["method"] == m && r["t_noise"] == t)
            .unwrap_or_else(|| panic!("no row {m} {t}"))
    };
    let motdetr = row("MOT-DETR-3D (gt)", "0.05");
    assert_eq!(motdetr["d_HOTA"].parse::<f64>().unwrap(), 0.0);
    let small = row("MOT-DETR-3D (gt)", "0.01")["d_map_error_m"]
        .parse::<f64>()
        .unwrap();
    let large = motdetr["d_map_error_m"].parse::<f64>().unwrap();
    assert!(
        small > 0.0 && large > small,
        "map error deltas {small}, {large}"
    );
    let md = std::fs::read_to_string(a.join("pose_noise.md")).unwrap();
    assert!(
        md.contains("| synthetic-random | 3D position (gt) | 0.05 |"),
        "{md}"
    );
    assert!(md.contains("the network is not re-run"), "{md}");
}

#[test]
fn bad_detection_files_exit_2_naming_the_file() {
    let data = robot_data();
    let dir = tmp("bad");
    let good = gt_detections(data, "gt", "3d", 1000, true);

    // Embedding of the wrong length in one view.
    let mut wrong = good.clone();
    let views = wrong["views"].as_object_mut().unwrap();
    let (view, dets) = views
        .iter_mut()
        .find(|(_, d)| !d.as_array().unwrap().is_empty())
        .unwrap();
    let view = view.clone();
    dets[0]["embedding"] = json!([1.0, 2.0]);
    let path = dir.join("wrong-length.json");
    write_json(&path, &wrong);
    let out = xtask(&eval_args(
        path.to_str().unwrap(),
        data,
        "real-sort",
        &dir.join("o1"),
        &[],
    ));
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("wrong-length.json") && e.contains(&view) && e.contains("embedding"),
        "{e}"
    );

    // NaN is not JSON.
    let path = dir.join("nan.json");
    let text = serde_json::to_string(&good)
        .unwrap()
        .replacen("0.9", "NaN", 1);
    std::fs::write(&path, text).unwrap();
    let out = xtask(&eval_args(
        path.to_str().unwrap(),
        data,
        "real-sort",
        &dir.join("o2"),
        &[],
    ));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nan.json"));

    // A view the sequences need is missing.
    let mut missing = good.clone();
    missing["views"].as_object_mut().unwrap().clear();
    let path = dir.join("missing.json");
    write_json(&path, &missing);
    let out = xtask(&eval_args(
        path.to_str().unwrap(),
        data,
        "real-sort",
        &dir.join("o3"),
        &[],
    ));
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("missing.json") && e.contains("model `gt`") && e.contains("lacks"),
        "{e}"
    );

    // An experiment without test views, named explicitly, is an error.
    let path = dir.join("good.json");
    write_json(&path, &good);
    let out = xtask(&eval_args(
        path.to_str().unwrap(),
        data,
        "synthetic-random",
        &dir.join("o4"),
        &[],
    ));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("synthetic-random"));
}

/// `--min-score` drops low-scoring detections before every method tracks: the perfect set
/// plus one low-scoring false positive per view has false positives (DetA below 1) without
/// it and none with it; a score outside [0, 1) is refused.
#[test]
fn min_score_drops_low_scoring_detections_for_every_method() {
    let data = robot_data();
    let dir = tmp("min-score");
    let mut noisy = gt_detections(data, "gt", "3d", 1000, true);
    for dets in noisy["views"].as_object_mut().unwrap().values_mut() {
        // Far from every tomato (top-left corner), with a fresh embedding and no position
        // near the plant: a false positive for every method.
        let mut junk = vec![0.0f32; 1000];
        junk[999] = 1.0;
        dets.as_array_mut().unwrap().push(json!({
            "bbox": [0.0, 0.0, 6.0, 6.0],
            "score": 0.2,
            "embedding": junk,
            "position": [5.0, 5.0, 5.0],
        }));
    }
    let path = dir.join("noisy.json");
    write_json(&path, &noisy);
    let dets = path.to_str().unwrap();
    let combined = |out: &Path, name: &str| -> Value {
        method(&read_json(&out.join("real-sort-r1/metrics.json")), name)["combined"].clone()
    };
    let kept_all = dir.join("all");
    ok(&xtask(&eval_args(dets, data, "real-sort", &kept_all, &[])));
    let filtered = dir.join("filtered");
    ok(&xtask(&eval_args(
        dets,
        data,
        "real-sort",
        &filtered,
        &["--min-score", "0.5"],
    )));
    for name in ["MOT-DETR-3D (gt)", "SORT (gt)", "3D position (gt)"] {
        let (all, kept) = (combined(&kept_all, name), combined(&filtered, name));
        assert!(all["DetA"].as_f64().unwrap() < 0.99, "{name}: {all}");
        assert!(all["CLR_FP"].as_f64().unwrap() > 0.0, "{name}: {all}");
        assert!(kept["DetA"].as_f64().unwrap() > 0.999, "{name}: {kept}");
        assert_eq!(kept["CLR_FP"].as_f64(), Some(0.0), "{name}: {kept}");
    }
    let eval_json = read_json(&filtered.join("eval.json"));
    assert_eq!(eval_json["options"]["min_score"], 0.5, "{eval_json}");

    for bad in ["1.5", "-0.1", "NaN"] {
        assert_eval_refuses(dets, data, "real-sort", &dir, "--min-score", bad);
    }
}

/// `gt-detections` of `data` into `file`, labelled `oracle`, with `extra` flags.
fn write_oracle(data: &Path, file: &Path, extra: &[&str]) {
    let mut args = vec![
        "gt-detections",
        "--data",
        data.to_str().unwrap(),
        "--out",
        file.to_str().unwrap(),
        "--label",
        "oracle",
    ];
    args.extend_from_slice(extra);
    ok(&xtask(&args));
}

/// `gt-detections --network fairmot`: one FairMOT row, tracked by JDE on perfect
/// detections. Between random views the published video rules (confirmation by overlap in
/// the next frame, the box motion gate) drop most of them; `--jde-activate-at-birth
/// --jde-motion appearance-only` lifts both and the one-hot embeddings track perfectly.
/// `eval.json` records the rules.
#[test]
fn jde_on_perfect_detections_with_and_without_the_video_rules() {
    let data = robot_data();
    let dir = tmp("gt-jde");
    let file = dir.join("gt.json");
    write_oracle(data, &file, &["--network", "fairmot"]);
    let hota = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        ok(&xtask(&eval_args(
            file.to_str().unwrap(),
            data,
            "real-random",
            &out,
            extra,
        )));
        let metrics = read_json(&out.join("real-random-r1/metrics.json"));
        let names: Vec<&str> = metrics["methods"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["method"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["FairMOT (oracle)"], "one JDE row only");
        let eval_json = read_json(&out.join("eval.json"));
        let c = &method(&metrics, "FairMOT (oracle)")["combined"];
        (c["HOTA"].as_f64().unwrap(), eval_json["options"].clone())
    };
    let (published, o) = hota("published", &[]);
    assert_eq!(o["jde_activate_at_birth"], false, "{o}");
    assert_eq!(o["jde_motion"], "fused", "{o}");
    let (lifted, o) = hota(
        "lifted",
        &["--jde-activate-at-birth", "--jde-motion", "appearance-only"],
    );
    assert_eq!(o["jde_activate_at_birth"], true, "{o}");
    assert_eq!(o["jde_motion"], "appearance_only", "{o}");
    assert!(lifted > 0.999, "lifted rules: HOTA {lifted}");
    assert!(published < 0.9, "published rules: HOTA {published}");
}

/// `gt-detections` writes the oracle detector's file: evaluated, MOT-DETR's row (perfect
/// boxes and one-hot identities) scores 1 and its map sits on the true centres; the
/// baselines' rows are perfect in detection. A missing dataset exits 2 naming it.
#[test]
fn gt_detections_are_the_perfect_detector() {
    let data = robot_data();
    let dir = tmp("gt-detections");
    let file = dir.join("gt.json");
    write_oracle(data, &file, &[]);
    let out = dir.join("out");
    ok(&xtask(&eval_args(
        file.to_str().unwrap(),
        data,
        "real-random",
        &out,
        &[],
    )));
    let metrics = read_json(&out.join("real-random-r1/metrics.json"));
    let m = method(&metrics, "MOT-DETR-3D (oracle)");
    for key in ["HOTA", "DetA", "AssA", "MOTA"] {
        assert!(m["combined"][key].as_f64().unwrap() > 0.999, "{key}: {m}");
    }
    assert!(m["map"]["mean_error_m"].as_f64().unwrap() < 1e-6);
    for name in ["SORT (oracle)", "3D position (oracle)", "Hybrid (oracle)"] {
        let c = &method(&metrics, name)["combined"];
        assert!(c["DetA"].as_f64().unwrap() > 0.99, "{name}: {c}");
    }

    let missing = dir.join("no-such-dataset");
    let run = xtask(&[
        "gt-detections",
        "--data",
        missing.to_str().unwrap(),
        "--out",
        dir.join("x.json").to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("no-such-dataset"));

    // An existing detections file is replaced only with --overwrite, by gt-detections and
    // by locate (whose --out is often the name of another detector's file).
    let before = std::fs::read(&file).unwrap();
    let again = |cmd: &[&str], extra: &[&str]| {
        let mut a: Vec<&str> = cmd.to_vec();
        a.extend([
            "--data",
            data.to_str().unwrap(),
            "--out",
            file.to_str().unwrap(),
        ]);
        a.extend(extra);
        xtask(&a)
    };
    let gt = ["gt-detections", "--label", "other"];
    let source = dir.join("gt.json");
    let locate = ["locate", "--detections", source.to_str().unwrap()];
    for cmd in [&gt[..], &locate[..]] {
        let out = again(cmd, &[]);
        assert_eq!(out.status.code(), Some(2), "{cmd:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--overwrite") && err.contains("gt.json"),
            "{err}"
        );
        assert_eq!(
            std::fs::read(&file).unwrap(),
            before,
            "{cmd:?} replaced the file"
        );
    }
    ok(&again(&gt, &["--overwrite"]));
    assert_ne!(std::fs::read(&file).unwrap(), before);

    // eval writes into a user's non-empty folder only with --overwrite; an earlier eval
    // output (the run above) is updated without it.
    let user = dir.join("user");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("table.md"), b"mine").unwrap();
    let dets = file.to_str().unwrap();
    let refused = xtask(&eval_args(dets, data, "real-random", &user, &[]));
    assert_eq!(refused.status.code(), Some(2));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("--overwrite") && err.contains("eval.json"),
        "{err}"
    );
    assert_eq!(std::fs::read(user.join("table.md")).unwrap(), b"mine");
    ok(&xtask(&eval_args(
        dets,
        data,
        "real-random",
        &user,
        &["--overwrite"],
    )));
    ok(&xtask(&eval_args(dets, data, "real-random", &out, &[])));
}

/// The same detections with a 1 prepended to every (one-hot) embedding: two identities are
/// then at cosine 1/2, distance 0.5, instead of 1.
fn with_shared_component(set: &Value) -> Value {
    let mut out = set.clone();
    for dets in out["views"].as_object_mut().unwrap().values_mut() {
        for d in dets.as_array_mut().unwrap() {
            let mut e = vec![json!(1.0)];
            e.extend(d["embedding"].as_array().unwrap().iter().cloned());
            d["embedding"] = Value::Array(e);
        }
    }
    out
}

/// `--cosine-gate`: embeddings whose identities lie at cosine distance 0.5 from each other
/// pass the paper's 0.8 gate, so new tomatoes take over the tracks of unseen ones (AssA
/// below 1); a gate of 0.3 separates them (AssA 1). The position-only rows do not change.
/// A gate that is not > 0 is refused.
#[test]
fn cosine_gate_decides_whether_similar_identities_merge() {
    let data = robot_data();
    let dir = tmp("cosine-gate");
    let set = with_shared_component(&gt_detections(data, "gt", "3d", 1000, true));
    let path = dir.join("similar.json");
    write_json(&path, &set);
    let dets = path.to_str().unwrap();
    let run = |gate: &str| -> Value {
        let out = dir.join(format!("gate-{gate}"));
        ok(&xtask(&eval_args(
            dets,
            data,
            "real-random",
            &out,
            &["--cosine-gate", gate],
        )));
        read_json(&out.join("real-random-r1/metrics.json"))
    };
    let (wide, tight) = (run("0.8"), run("0.3"));
    let assa = |m: &Value, name: &str| method(m, name)["combined"]["AssA"].as_f64().unwrap();
    assert!(assa(&wide, "MOT-DETR-3D (gt)") < 0.99, "{wide}");
    assert!(assa(&tight, "MOT-DETR-3D (gt)") > 0.999, "{tight}");
    assert_eq!(assa(&wide, "SORT (gt)"), assa(&tight, "SORT (gt)"));
    assert_eq!(
        assa(&wide, "3D position (gt)"),
        assa(&tight, "3D position (gt)")
    );

    let out = xtask(&eval_args(
        dets,
        data,
        "real-random",
        &dir.join("bad"),
        &["--cosine-gate", "0"],
    ));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--cosine-gate"));
}

/// The 3D filter's variances: with the authors' R = P0 = 0.01 m² (10 cm per axis) the 3D
/// position tracker's gate spans tens of centimetres, so a tomato seen for the first time
/// takes over the track of an unseen neighbour; with 1 cm² and no process noise the exact
/// positions of ground-truth detections keep every tomato apart (AssA 1). `eval.json`
/// records the settings; out-of-range values exit 2 naming the flag.
#[test]
fn filter_variances_decide_whether_neighbours_merge_in_3d() {
    let data = robot_data();
    let dir = tmp("filter-variances");
    let path = dir.join("gt.json");
    write_json(&path, &gt_detections(data, "gt", "3d", 1000, true));
    let dets = path.to_str().unwrap();
    let run = |name: &str, extra: &[&str]| real_random_r1(dets, data, &dir.join(name), extra);
    let (wide, wide_opts) = run("authors", &[]);
    let tight_flags = [
        "--initial-variance",
        "0.0001",
        "--measurement-variance",
        "0.0001",
        "--process-variance",
        "0",
        "--hybrid-weight",
        "0.8",
        "--hybrid-normalise",
        "gate",
        "--hybrid-cosine-gate",
        "0.5",
    ];
    let (tight, tight_opts) = run("tight", &tight_flags);
    let assa = |m: &Value, name: &str| method(m, name)["combined"]["AssA"].as_f64().unwrap();
    assert!(assa(&wide, "3D position (gt)") < 0.99, "{wide}");
    assert!(assa(&tight, "3D position (gt)") > 0.999, "{tight}");
    // SORT associates on its own box filter.
    assert_eq!(assa(&wide, "SORT (gt)"), assa(&tight, "SORT (gt)"));
    let opts = &wide_opts["options"];
    assert_eq!(opts["filter"]["measurement_variance"], 0.01, "{wide_opts}");
    assert_eq!(opts["hybrid_weight"], 0.5, "{wide_opts}");
    assert_eq!(opts["hybrid_normalisation"], "max", "{wide_opts}");
    assert_eq!(opts["hybrid_cosine_gate"], 0.8, "{wide_opts}");
    let opts = &tight_opts["options"];
    assert_eq!(opts["filter"]["initial_variance"], 0.0001, "{tight_opts}");
    assert_eq!(opts["filter"]["process_variance"], 0.0, "{tight_opts}");
    assert_eq!(opts["hybrid_weight"], 0.8, "{tight_opts}");
    assert_eq!(opts["hybrid_normalisation"], "gate", "{tight_opts}");
    assert_eq!(opts["hybrid_cosine_gate"], 0.5, "{tight_opts}");
    assert_eq!(opts["cosine_gate"], 0.8, "{tight_opts}");

    for (flag, value) in [
        ("--measurement-variance", "0"),
        ("--initial-variance", "nan"),
        ("--process-variance", "inf"),
        ("--hybrid-weight", "1.5"),
        ("--hybrid-cosine-gate", "0"),
    ] {
        assert_eval_refuses(dets, data, "real-random", &dir, flag, value);
    }
}

/// `--centre-shift`: ground-truth detections whose positions lie on the side of the fruit
/// facing the camera (the true centre moved towards the camera so that one box radius at the
/// new distance leads back to it) give a map about a radius off the true centres; with
/// `--centre-shift 1` the map is back on them (MOT-DETR's map: its one-hot embeddings
/// associate perfectly, so each map object averages one tomato's positions). `eval.json` records the shift; out of range
/// exits 2.
#[test]
fn centre_shift_moves_surface_positions_back_to_the_centre() {
    let data = robot_data();
    let dir = tmp("centre-shift");
    let coco = read_json(&data.join("annotations.json"));
    let mut cameras = BTreeMap::new();
    for im in coco["images"].as_array().unwrap() {
        let stem = Path::new(im["file_name"].as_str().unwrap())
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let cam = read_json(&data.join(im["camera_file"].as_str().unwrap()));
        let centre: Vec<f64> = serde_json::from_value(cam["pose"]["translation"].clone()).unwrap();
        cameras.insert(stem, (centre, cam["intrinsics"]["fx"].as_f64().unwrap()));
    }
    let mut set = gt_detections(data, "gt", "3d", 1000, true);
    let mut moved = 0;
    for (stem, dets) in set["views"].as_object_mut().unwrap() {
        let (c, fx) = &cameras[stem];
        for d in dets.as_array_mut().unwrap() {
            let p: Vec<f64> = serde_json::from_value(d["position"].clone()).unwrap();
            let b: Vec<f64> = serde_json::from_value(d["bbox"].clone()).unwrap();
            let half = 0.5 * b[2].max(b[3]) / fx;
            // surface = c + (p - c) / (1 + half): then surface + half * |surface - c| along
            // the ray is p again.
            let surface: Vec<f64> = (0..3)
                .map(|k| c[k] + (p[k] - c[k]) / (1.0 + half))
                .collect();
            d["position"] = json!(surface);
            moved += 1;
        }
    }
    assert!(moved > 0);
    let path = dir.join("surface.json");
    write_json(&path, &set);
    let dets = path.to_str().unwrap();
    let run = |name: &str, extra: &[&str]| real_random_r1(dets, data, &dir.join(name), extra);
    let map_error = |m: &Value| {
        method(m, "MOT-DETR-3D (gt)")["map"]["mean_error_m"]
            .as_f64()
            .unwrap()
    };
    let (surface, surface_opts) = run("surface", &[]);
    let (shifted, shifted_opts) = run("shifted", &["--centre-shift", "1"]);
    assert!(map_error(&surface) > 0.01, "{surface}");
    assert!(map_error(&shifted) < 1e-6, "{shifted}");
    assert_eq!(surface_opts["options"]["centre_shift"], 0.0);
    assert_eq!(shifted_opts["options"]["centre_shift"], 1.0);
    for bad in ["-1", "nan", "4"] {
        assert_eval_refuses(dets, data, "real-random", &dir, "--centre-shift", bad);
    }
}

/// `--map-min-hits`: a false positive seen in one view only (a far-off position and an
/// embedding of its own, so every tracker opens a new object for it) is a spurious map
/// object at the default 1 and none at 2 (ground-truth detections otherwise, tight filter), while the tracks, and so every MOT column, stay
/// the same. `eval.json` records the value; 0 exits 2.
#[test]
fn map_min_hits_leaves_one_off_false_positives_out_of_the_map() {
    let data = robot_data();
    let dir = tmp("map-min-hits");
    let mut set = gt_detections(data, "gt", "3d", 1000, true);
    for (k, dets) in set["views"]
        .as_object_mut()
        .unwrap()
        .values_mut()
        .enumerate()
    {
        let mut embedding = vec![0.0f32; 1000];
        embedding[999 - k] = 1.0;
        dets.as_array_mut().unwrap().push(json!({
            "bbox": [2.0, 2.0, 12.0, 12.0],
            "score": 0.9,
            "embedding": embedding,
            "position": [5.0 + k as f64, 5.0, 5.0],
        }));
    }
    let path = dir.join("with-false-positives.json");
    write_json(&path, &set);
    let dets = path.to_str().unwrap();
    // The tight 3D filter keeps the true tomatoes apart in every row (see
    // `filter_variances_decide_whether_neighbours_merge_in_3d`), so all that is spurious
    // is the false positives.
    let tight = [
        "--initial-variance",
        "0.0001",
        "--measurement-variance",
        "0.0001",
        "--process-variance",
        "0",
    ];
    let run = |name: &str, extra: &[&str]| {
        let flags: Vec<&str> = tight.iter().chain(extra).copied().collect();
        real_random_r1(dets, data, &dir.join(name), &flags)
    };
    let (all, all_opts) = run("all", &[]);
    let (seen_twice, twice_opts) = run("twice", &["--map-min-hits", "2"]);
    for name in ["MOT-DETR-3D (gt)", "3D position (gt)", "Hybrid (gt)"] {
        let map = |m: &Value, key: &str| method(m, name)["map"][key].as_u64().unwrap();
        // One false positive in each of the sequence's 6 views.
        assert!(map(&all, "spurious") >= 6, "{name}: {all}");
        assert_eq!(map(&seen_twice, "spurious"), 0, "{name}: {seen_twice}");
        assert!(map(&seen_twice, "matched") > 0, "{name}: {seen_twice}");
        assert_eq!(
            method(&all, name)["combined"],
            method(&seen_twice, name)["combined"],
            "{name}: the filter must not touch the tracks"
        );
    }
    assert_eq!(all_opts["options"]["map_min_hits"], 1);
    assert_eq!(twice_opts["options"]["map_min_hits"], 2);
    assert_eval_refuses(dets, data, "real-random", &dir, "--map-min-hits", "0");
}

/// `locate` on ground-truth boxes: mean and median give points of the fruit's visible
/// surface, a few cm from the true centres the file held; the sphere fit gives the centres
/// (to a few mm); boxes, scores and embeddings are copied unchanged, the
/// label gets the reducer; a view the dataset lacks exits 2 naming it.
#[test]
fn locate_recomputes_positions_from_the_depth() {
    let data = robot_data();
    let dir = tmp("locate");
    let gt = gt_detections(data, "gt", "3d", 1000, true);
    let path = dir.join("gt.json");
    write_json(&path, &gt);
    for reducer in ["mean", "median", "sphere"] {
        let out = dir.join(format!("{reducer}.json"));
        ok(&xtask(&[
            "locate",
            "--detections",
            path.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--reducer",
            reducer,
            "--out",
            out.to_str().unwrap(),
        ]));
        let located = read_json(&out);
        assert_eq!(located["model"], format!("gt-{reducer}"));
        let mut distances = Vec::new();
        for (view, dets) in gt["views"].as_object().unwrap() {
            let new = located["views"][view].as_array().unwrap();
            let old = dets.as_array().unwrap();
            assert_eq!(new.len(), old.len(), "{view}");
            for (n, o) in new.iter().zip(old) {
                for key in ["bbox", "score"] {
                    assert_eq!(n[key], o[key], "{view}: {key}");
                }
                // Embeddings are f32 in the file.
                let f32s = |v: &Value| -> Vec<f32> { serde_json::from_value(v.clone()).unwrap() };
                assert_eq!(f32s(&n["embedding"]), f32s(&o["embedding"]), "{view}");
                if let (Some(p), Some(c)) = (n["position"].as_array(), o["position"].as_array()) {
                    let d: f64 = p
                        .iter()
                        .zip(c)
                        .map(|(a, b)| (a.as_f64().unwrap() - b.as_f64().unwrap()).powi(2))
                        .sum();
                    distances.push(d.sqrt());
                }
            }
        }
        assert!(
            distances.len() > 20,
            "{reducer}: {} located",
            distances.len()
        );
        distances.sort_by(f64::total_cmp);
        let median = distances[distances.len() / 2];
        // Surface points lie about a radius (1-3.5 cm) from the centre; a sphere fitted to
        // them finds the centre itself (within the depth PNG's millimetre steps).
        let expected = if reducer == "sphere" {
            0.0..0.003
        } else {
            0.005..0.05
        };
        assert!(
            expected.contains(&median),
            "{reducer}: median distance to the true centre {median} m"
        );
    }
    let never = dir.join("never.json");
    assert_refuses_foreign_view(&dir, &gt, |file| {
        let (data, never) = (data.to_str().unwrap(), never.to_str().unwrap());
        [
            "locate",
            "--detections",
            file,
            "--data",
            data,
            "--out",
            never,
        ]
        .map(String::from)
        .to_vec()
    });
    assert!(!never.exists());
    for (flag, value) in [
        ("--sphere-min-radius", "0"),
        ("--sphere-max-radius", "0.001"),
    ] {
        let out = xtask(&[
            "locate",
            "--detections",
            path.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--reducer",
            "sphere",
            flag,
            value,
            "--out",
            dir.join("never.json").to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(flag));
    }
}

/// `eval --positions median`: a file whose positions are all wrong (one far-off point)
/// scores no map match as it is (`file`), and matches again once eval recomputes them
/// from the depth (the median of each box's central half, moved one radius back to the
/// centre); the MOT columns of the rows that do not use positions stay the same.
/// `eval.json` records the choice.
#[test]
fn eval_positions_recomputes_them_from_the_depth() {
    let data = robot_data();
    let dir = tmp("eval-positions");
    let mut set = gt_detections(data, "gt", "3d", 1000, true);
    for dets in set["views"].as_object_mut().unwrap().values_mut() {
        for d in dets.as_array_mut().unwrap() {
            d["position"] = json!([9.0, 9.0, 9.0]);
        }
    }
    let path = dir.join("wrong-positions.json");
    write_json(&path, &set);
    let dets = path.to_str().unwrap();
    let run = |name: &str, extra: &[&str]| real_random_r1(dets, data, &dir.join(name), extra);
    let (file, file_opts) = run("file", &[]);
    let (median, median_opts) = run("median", &["--positions", "median", "--centre-shift", "1"]);
    let map = |m: &Value, key: &str| method(m, "MOT-DETR-3D (gt)")["map"][key].clone();
    assert_eq!(map(&file, "matched"), 0, "{file}");
    assert!(map(&median, "matched").as_u64().unwrap() > 0, "{median}");
    assert!(
        map(&median, "mean_error_m").as_f64().unwrap() < 0.02,
        "{median}"
    );
    for name in ["MOT-DETR-3D (gt)", "SORT (gt)"] {
        assert_eq!(
            method(&file, name)["combined"]["HOTA"],
            method(&median, name)["combined"]["HOTA"],
            "{name}"
        );
    }
    assert_eq!(file_opts["options"]["positions"], "file");
    assert_eq!(median_opts["options"]["positions"], "median");
}

/// `embedding-check` on ground-truth detections: one-hot identities are at distance ~0
/// (same) and 1 (different); with a shared component the different pairs move to 0.5, so
/// the 0.8 gate admits them all and 0.3 none; the nearest identity is always the own one.
/// A view the dataset lacks exits 2.
#[test]
fn embedding_check_measures_same_and_different_pairs_per_gate() {
    let data = robot_data();
    let dir = tmp("embedding-check");
    let check = |set: &Value, name: &str| -> Value {
        let path = dir.join(name);
        write_json(&path, set);
        let out = xtask(&[
            "embedding-check",
            "--detections",
            path.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--gates",
            "0.3,0.8",
            "--json",
        ]);
        ok(&out);
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let distinct = gt_detections(data, "gt", "3d", 1000, true);
    let r = check(&distinct, "distinct.json");
    assert!(r["same_pairs"].as_u64().unwrap() > 0 && r["different_pairs"].as_u64().unwrap() > 0);
    assert_eq!(r["matched"], r["detections"], "{r}");
    assert!(r["same_quartiles"][2].as_f64().unwrap() < 0.01, "{r}");
    assert!(
        (r["different_quartiles"][1].as_f64().unwrap() - 1.0).abs() < 0.01,
        "{r}"
    );
    assert_eq!(r["gates"][1], json!([0.8, 1.0, 0.0]), "{r}");
    // Distinct embeddings and the true centres: every detection's nearest identity is its own.
    let nearest = &r["nearest"];
    assert!(nearest["queries"].as_u64().unwrap() > 0, "{r}");
    assert_eq!(nearest["appearance_top1"], json!(1.0), "{r}");
    assert_eq!(nearest["position_queries"], nearest["queries"], "{r}");
    assert_eq!(nearest["position_top1"], json!(1.0), "{r}");

    let similar = with_shared_component(&distinct);
    let r = check(&similar, "similar.json");
    assert!(
        (r["different_quartiles"][1].as_f64().unwrap() - 0.5).abs() < 0.01,
        "{r}"
    );
    assert_eq!(r["gates"], json!([[0.3, 1.0, 0.0], [0.8, 1.0, 1.0]]), "{r}");
    // A shared component moves every pair but not the ranking.
    assert_eq!(r["nearest"]["appearance_top1"], json!(1.0), "{r}");
    // Without positions only appearance is ranked.
    let blind = gt_detections(data, "gt", "3d", 1000, false);
    let r = check(&blind, "blind.json");
    assert_eq!(r["nearest"]["position_queries"], json!(0), "{r}");
    assert_eq!(r["nearest"]["position_top1"], json!(0.0), "{r}");

    assert_refuses_foreign_view(&dir, &distinct, |file| {
        let data = data.to_str().unwrap();
        ["embedding-check", "--detections", file, "--data", data]
            .map(String::from)
            .to_vec()
    });
}

/// Every box of `set` grown by `factor` about its centre (a detector that frames too much).
fn grown_boxes(set: &Value, factor: f64) -> Value {
    let mut out = set.clone();
    for dets in out["views"].as_object_mut().unwrap().values_mut() {
        for d in dets.as_array_mut().unwrap() {
            let b: Vec<f64> = serde_json::from_value(d["bbox"].clone()).unwrap();
            let (cx, cy) = (b[0] + b[2] / 2.0, b[1] + b[3] / 2.0);
            let (w, h) = (b[2] * factor, b[3] * factor);
            d["bbox"] = json!([cx - w / 2.0, cy - h / 2.0, w, h]);
        }
    }
    out
}

/// Mean IoU of each box of `a` with the box at the same place in `b`.
fn mean_iou(a: &Value, b: &Value) -> f64 {
    let iou = |p: &[f64], q: &[f64]| {
        let iw = ((p[0] + p[2]).min(q[0] + q[2]) - p[0].max(q[0])).max(0.0);
        let ih = ((p[1] + p[3]).min(q[1] + q[3]) - p[1].max(q[1])).max(0.0);
        iw * ih / (p[2] * p[3] + q[2] * q[3] - iw * ih)
    };
    let mut v = Vec::new();
    for (view, dets) in a["views"].as_object().unwrap() {
        for (x, y) in dets
            .as_array()
            .unwrap()
            .iter()
            .zip(b["views"][view].as_array().unwrap())
        {
            let p: Vec<f64> = serde_json::from_value(x["bbox"].clone()).unwrap();
            let q: Vec<f64> = serde_json::from_value(y["bbox"].clone()).unwrap();
            v.push(iou(&p, &q));
        }
    }
    assert!(v.len() > 20, "{} boxes", v.len());
    v.iter().sum::<f64>() / v.len() as f64
}

/// `locate --refine-boxes`: true boxes grown by 40 % come back much closer to the true ones
/// (the fruit's pixels in the depth), scores and count unchanged; bad settings exit 2 naming
/// the flag.
#[test]
fn locate_refine_boxes_tightens_grown_boxes_to_the_fruit() {
    let data = robot_data();
    let dir = tmp("refine-boxes");
    let gt = gt_detections(data, "gt", "3d", 1000, true);
    let grown = grown_boxes(&gt, 1.4);
    let path = dir.join("grown.json");
    write_json(&path, &grown);
    let out = dir.join("refined.json");
    let args = |extra: &[&str], out: &Path| {
        let mut v = vec![
            "locate",
            "--detections",
            path.to_str().unwrap(),
            "--data",
            data.to_str().unwrap(),
            "--reducer",
            "median",
            "--refine-boxes",
            "--out",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        v.push(out.to_str().unwrap().to_string());
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    ok(&xtask(&args(&[], &out)));
    let refined = read_json(&out);
    let (before, after) = (mean_iou(&grown, &gt), mean_iou(&refined, &gt));
    assert!(before < 0.55, "grown boxes: mean IoU {before}");
    // Measured 0.51 -> 0.73: the box-implied radius is 40 % too large here, so some leaf
    // and neighbour pixels join the fruit's.
    assert!(
        after > before + 0.15,
        "refined boxes: mean IoU {after} (grown {before})"
    );
    for (view, dets) in grown["views"].as_object().unwrap() {
        let new = refined["views"][view].as_array().unwrap();
        assert_eq!(new.len(), dets.as_array().unwrap().len());
        for (n, o) in new.iter().zip(dets.as_array().unwrap()) {
            assert_eq!(n["score"], o["score"], "{view}");
        }
    }
    for (flag, value) in [
        ("--box-radius-factor", "0"),
        ("--box-window-growth", "0.5"),
        ("--box-min-iou", "2"),
    ] {
        let never = dir.join("never.json");
        let res = xtask(&args(&[flag, value], &never));
        assert_eq!(res.status.code(), Some(2), "{flag} {value}");
        assert!(String::from_utf8_lossy(&res.stderr).contains(flag));
        assert!(!never.exists());
    }
}

/// `eval --boxes depth`: with grown boxes, the 3D file's rows localise better (LocA up),
/// the 2D file's row keeps its boxes (same HOTA with and without), `eval.json` records
/// the settings, and the files' own positions are refused with it.
#[test]
fn eval_boxes_depth_refines_3d_boxes_only() {
    let data = robot_data();
    let dir = tmp("eval-boxes");
    let gt = gt_detections(data, "gt", "3d", 1000, true);
    let mut grown = grown_boxes(&gt, 1.4);
    let p3 = dir.join("grown-3d.json");
    write_json(&p3, &grown);
    grown["model"] = json!("gt2d");
    grown["input"] = json!("2d");
    let p2 = dir.join("grown-2d.json");
    write_json(&p2, &grown);
    let dets = format!("{},{}", p3.display(), p2.display());
    let median = ["--positions", "median", "--centre-shift", "1"];
    let (file, file_opts) = real_random_r1(&dets, data, &dir.join("file"), &median);
    // A refinement setting is checked even where it is unused (`--boxes file`).
    let nan = dir.join("nan");
    let bad = xtask(&[
        "eval",
        "--data",
        data.to_str().unwrap(),
        "--detections",
        &dets,
        "--out",
        nan.to_str().unwrap(),
        "--box-radius-factor",
        "NaN",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("--box-radius-factor"), "{err}");
    assert!(!nan.exists());
    let mut depth_args = median.to_vec();
    depth_args.extend(["--boxes", "depth"]);
    let (depth, depth_opts) = real_random_r1(&dets, data, &dir.join("depth"), &depth_args);
    let loca = |m: &Value, name: &str| method(m, name)["combined"]["LocA"].as_f64().unwrap();
    assert!(
        loca(&depth, "MOT-DETR-3D (gt)") > loca(&file, "MOT-DETR-3D (gt)") + 0.05,
        "LocA {} -> {}",
        loca(&file, "MOT-DETR-3D (gt)"),
        loca(&depth, "MOT-DETR-3D (gt)")
    );
    assert_eq!(
        method(&file, "MOT-DETR-2D (gt2d)")["combined"]["HOTA"],
        method(&depth, "MOT-DETR-2D (gt2d)")["combined"]["HOTA"]
    );
    assert!(file_opts["options"]["box_refine"].is_null());
    assert_eq!(depth_opts["options"]["box_refine"]["radius_factor"], 1.25);
    let out = xtask(&eval_args(
        &dets,
        data,
        "real-random",
        &dir.join("bad"),
        &["--boxes", "depth"],
    ));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--positions"));
}

/// `eval --rerun`: without the `rerun` feature refused before any work, saying how to build
/// it; with it one recording of a named sequence, or one per drawn sequence into a folder,
/// and a sequence that was not drawn refused naming `--rerun-sequence`.
#[test]
fn eval_rerun_records_a_sequence_or_all_of_them() {
    let data = robot_data();
    let dir = tmp("rerun");
    let gt = dir.join("gt.json");
    ok(&xtask(&[
        "gt-detections",
        "--data",
        data.to_str().unwrap(),
        "--out",
        gt.to_str().unwrap(),
    ]));
    let rrd = dir.join("one.rrd");
    let run = |out: &str, extra: &[&str]| {
        xtask(&eval_args(
            gt.to_str().unwrap(),
            data,
            "real-sort",
            &dir.join(out),
            extra,
        ))
    };
    let one = run(
        "one",
        &["--rerun", rrd.to_str().unwrap(), "--rerun-row", "1"],
    );
    if !cfg!(feature = "rerun") {
        assert_eq!(one.status.code(), Some(2));
        let err = String::from_utf8_lossy(&one.stderr);
        assert!(err.contains("--features rerun"), "{err}");
        assert!(
            !dir.join("one").exists() && !rrd.exists(),
            "refused before any work"
        );
        return;
    }
    ok(&one);
    assert!(rrd.is_file());
    let said = String::from_utf8_lossy(&one.stdout);
    assert!(said.contains("6 frames"), "{said}");

    let folder = dir.join("all");
    let all = run(
        "all",
        &[
            "--rerun",
            folder.to_str().unwrap(),
            "--rerun-sequence",
            "all",
        ],
    );
    ok(&all);
    let files: Vec<_> = std::fs::read_dir(&folder).unwrap().collect();
    // 3 repetitions of Real-Sort's drawn sequences, one file each.
    assert!(files.len() >= 3, "{files:?}");

    let bad = run(
        "bad",
        &["--rerun", rrd.to_str().unwrap(), "--rerun-sequence", "nope"],
    );
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("--rerun-sequence") && err.contains("nope"),
        "{err}"
    );
}

//! End-to-end tests of `train`, `eval --model` and `demo` on a tiny generated dataset: a
//! run stopped and resumed equals an uninterrupted one, its checkpoint feeds `eval`, and
//! bad input exits with code 2 and a message naming the problem.
#![cfg(feature = "model")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .expect("xtask binary runs")
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "xtask failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

mod common;
use common::Tmp;

fn tmp(name: &str) -> Tmp {
    common::scratch("train-cli", name)
}

fn generate(dir: &Path, test_plants: &str) {
    let d = dir.to_str().unwrap();
    ok(&xtask(&[
        "generate",
        "--plants",
        "2",
        "--views",
        "4",
        "--out",
        d,
        "--seed",
        "3",
        "--width",
        "96",
        "--height",
        "64",
        "--test-plants",
        test_plants,
        "--val-fraction",
        "0.5",
        "--no-pcd",
        "--background-plants",
        "0",
    ]));
}

fn train_args(data: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "train",
        "--preset",
        "tiny-3d",
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--epochs",
        "2",
        "--batch-size",
        "2",
        "--sizes",
        "64x96,32x64",
        "--seed",
        "5",
        "--checkpoint-every",
        "1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

/// A run's `log.csv` without its timing column (`seconds`, the 4th): what two runs of one
/// schedule must agree on to the last bit.
fn losses_csv(run: &Path) -> Vec<String> {
    std::fs::read_to_string(run.join("log.csv"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut c: Vec<&str> = l.split(',').collect();
            c.remove(3);
            c.join(",")
        })
        .collect()
}

#[test]
fn train_resume_eval_and_demo_errors() {
    let dir = tmp("all");
    let data = dir.join("data");
    generate(&data, "0");

    // Uninterrupted run.
    let a = dir.join("a");
    ok(&xtask(&train_args(&data, &a, &[])));
    // The same run, stopped after one step, then resumed.
    let b = dir.join("b");
    let out = xtask(&train_args(&data, &b, &["--stop-after", "1"]));
    ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("--resume"));
    ok(&xtask(&["train", "--out", b.to_str().unwrap(), "--resume"]));
    // Every step's loss, to the last bit, equals the uninterrupted run's (log.csv minus its
    // timing column). The weight files are not compared byte for byte: Burn gives every
    // parameter a random id per process and stores it in the file (the in-process test in
    // motdetr_model::fit compares the bytes).
    assert_eq!(losses_csv(&a).len(), 1 + 2 * 2, "2 epochs x 2 batches");
    assert_eq!(
        losses_csv(&a),
        losses_csv(&b),
        "resumed run's losses differ"
    );
    for f in ["run.json", "loss.png", "log.json", "best/best.json"] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    // The ID loss over each box's own plant: recorded in run.json, honoured on resume
    // (the loss refuses targets without their plant's classes), and smaller than over all
    // identities at the same first step (same seed, same network, fewer classes).
    let c = dir.join("seq");
    let out = xtask(&train_args(
        &data,
        &c,
        &["--id-classes", "sequence", "--stop-after", "1"],
    ));
    ok(&out);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("ID loss within each of"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(c.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["train"]["loss"]["id_within_sequence"], true, "{run}");
    ok(&xtask(&["train", "--out", c.to_str().unwrap(), "--resume"]));
    let id_loss = |d: &Path, row: usize| -> f64 {
        let t = std::fs::read_to_string(d.join("log.csv")).unwrap();
        let head: Vec<&str> = t.lines().next().unwrap().split(',').collect();
        let col = head.iter().position(|h| *h == "id").unwrap();
        t.lines()
            .nth(1 + row)
            .unwrap()
            .split(',')
            .nth(col)
            .unwrap()
            .parse()
            .unwrap()
    };
    assert_eq!(losses_csv(&c).len(), losses_csv(&a).len());
    assert!(
        id_loss(&c, 0) < id_loss(&a, 0),
        "{} vs {}",
        id_loss(&c, 0),
        id_loss(&a, 0)
    );

    // The query source (with the paper recipe's hue jitter and the zero residual init):
    // recorded in run.json in today's shape, and a value that is not one of the choices is
    // refused by the parser, naming them, before any folder is written.
    let r = dir.join("selected");
    let flags = [
        "--query-source",
        "selected-with-content",
        "--hue",
        "0.05",
        "--residual-init",
        "zero",
        "--stop-after",
        "1",
    ];
    ok(&xtask(&train_args(&data, &r, &flags)));
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["model"]["queries"], "SelectedWithContent", "{run}");
    assert!(run["model"].get("token_queries").is_none(), "{run}");
    assert_eq!(run["augment"]["hue"], 0.05, "{run}");
    assert_eq!(run["model"]["backbone"]["residual_init"], "Zero", "{run}");
    let plain: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("run.json")).unwrap()).unwrap();
    assert_eq!(plain["augment"]["hue"], 0.0, "hue is off by default");
    assert_eq!(
        plain["model"]["backbone"]["residual_init"], "Kaiming",
        "{plain}"
    );
    let bad = xtask(&train_args(
        &data,
        &dir.join("init-bad"),
        &["--residual-init", "xavier"],
    ));
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("kaiming") && stderr.contains("zero"),
        "{stderr}"
    );
    assert!(!dir.join("init-bad").exists());
    let bad = xtask(&train_args(
        &data,
        &dir.join("selected-bad"),
        &["--query-source", "tokens"],
    ));
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(stderr.contains("selected-with-content"), "{stderr}");
    assert!(!dir.join("selected-bad").join("run.json").exists());

    // A second start into the same folder is refused.
    let again = xtask(&train_args(&data, &a, &[]));
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("already holds a training run"));
    // So is a start into a folder that is not a run: its files stay as they were.
    let user = dir.join("user");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("log.csv"), b"mine").unwrap();
    let out = xtask(&train_args(&data, &user, &[]));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--out") && err.contains("holds no training run"),
        "{err}"
    );
    assert_eq!(std::fs::read(user.join("log.csv")).unwrap(), b"mine");
    assert!(!user.join("run.json").exists());
    // Non-finite or out-of-range settings are refused before anything is written.
    for (flag, value) in [
        ("--lr", "NaN"),
        ("--lr", "0"),
        ("--dropout", "1.5"),
        ("--ce-weight", "inf"),
        ("--hue", "0.7"),
        // Sizes whose buffers cannot exist: refused, not an abort on allocation.
        ("--sizes", "100000x100000"),
        ("--queries", "100000000"),
    ] {
        let nan = dir.join("nan");
        let out = xtask(&train_args(&data, &nan, &[flag, value]));
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(&format!("{flag} {value}")), "{err}");
        assert!(!nan.exists(), "{flag} {value}: a folder was written");
    }
    // --queries must be at least the most tomatoes in a view, as its help says.
    let out = xtask(&train_args(&data, &dir.join("q"), &["--queries", "1"]));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--queries 1 must be at least"), "{err}");
    assert!(!dir.join("q").join("run.json").exists());
    // A run killed before its first checkpoint (run.json and a half-saved last.tmp/ only):
    // --resume says how to go on, and starting it again reuses the folder.
    let never = dir.join("never");
    std::fs::create_dir_all(never.join("last.tmp")).unwrap();
    std::fs::copy(a.join("run.json"), never.join("run.json")).unwrap();
    let out = xtask(&["train", "--out", never.to_str().unwrap(), "--resume"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("without --resume"), "{err}");
    let out = xtask(&train_args(&data, &never, &["--stop-after", "1"]));
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("starting it again in place"), "{stdout}");
    assert!(never.join("last/model.bpk").is_file() && !never.join("last.tmp").exists());
    // --resume takes the run's own settings: others typed with it are refused, by name.
    let out = xtask(&[
        "train",
        "--out",
        never.to_str().unwrap(),
        "--resume",
        "--lr",
        "0.5",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--lr") && err.contains("run.json"), "{err}");

    // The checkpoint feeds eval --model on a test set.
    let test = dir.join("test");
    generate(&test, "2");
    let ev = dir.join("eval");
    // `eval --model a` on the test set with network pose noise, into `out`.
    let eval_a = |out: &Path, extra: &[&str]| {
        let (model, data, out) = (
            a.to_str().unwrap(),
            test.to_str().unwrap(),
            out.to_str().unwrap(),
        );
        let mut args = vec!["eval", "--model", model, "--data", data];
        args.extend([
            "--experiment",
            "synthetic-random",
            "--reps",
            "2",
            "--len",
            "4",
        ]);
        args.extend(["--seed", "1", "--pose-noise", "0.05", "--out", out]);
        args.extend(extra);
        xtask(&args)
    };
    ok(&eval_a(&ev, &[]));
    let read = |name: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(ev.join("detections").join(name)).unwrap()).unwrap()
    };
    let dets = read("a.json");
    assert_eq!(dets["input"], "3d");
    assert_eq!(
        dets["views"].as_object().unwrap().len(),
        8,
        "every test view detected"
    );
    // Pose noise goes through the network: a second pass on noisy clouds, whose network
    // outputs (scores, embeddings) and positions differ from the clean pass.
    let noisy = read("a-pose-noise-0.05-seed-1.json");
    assert_eq!(noisy["views"].as_object().unwrap().len(), 8);
    assert_ne!(
        dets["views"], noisy["views"],
        "the noisy pass gave the clean detections"
    );
    let table6 = std::fs::read_to_string(ev.join("pose_noise.md")).unwrap();
    assert!(table6.contains("The network ran again"), "{table6}");
    // Positions recomputed from the clean depth would undo that noise: refused.
    let out = eval_a(&dir.join("eval-positions"), &["--positions", "median"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--positions median"));
    // So would boxes refined from it.
    let out = eval_a(
        &dir.join("eval-boxes"),
        &["--positions", "median", "--boxes", "depth"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--boxes depth"));
    // A test-time input scale: its own file and label, boxes in the view's pixels,
    // other boxes than at the native scale; a scale out of range exits 2 naming the flag.
    let ev2 = dir.join("eval-x2");
    ok(&eval_a(&ev2, &["--input-scale", "2"]));
    let scaled: serde_json::Value =
        serde_json::from_slice(&std::fs::read(ev2.join("detections/a-x2.json")).unwrap()).unwrap();
    assert_eq!(scaled["model"], "a-x2");
    assert_eq!(scaled["views"].as_object().unwrap().len(), 8);
    let boxes: Vec<Vec<f64>> = scaled["views"]
        .as_object()
        .unwrap()
        .values()
        .flat_map(|v| v.as_array().unwrap().iter())
        .map(|d| serde_json::from_value(d["bbox"].clone()).unwrap())
        .collect();
    assert!(!boxes.is_empty());
    // Box centres are sigmoid outputs times the network's input size (192 x 128 here):
    // back in the view's pixels they lie in 96 x 64.
    for b in &boxes {
        let (cx, cy) = (b[0] + b[2] / 2.0, b[1] + b[3] / 2.0);
        assert!(
            (0.0..=96.0 + 1e-6).contains(&cx) && (0.0..=64.0 + 1e-6).contains(&cy),
            "{b:?}: centre outside the 96 x 64 view"
        );
    }
    assert_ne!(scaled["views"], dets["views"]);
    for bad in ["0", "NaN", "5"] {
        let out = eval_a(&dir.join("eval-bad-scale"), &["--input-scale", bad]);
        assert_eq!(out.status.code(), Some(2), "--input-scale {bad}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("--input-scale"));
    }
    let table = std::fs::read_to_string(ev.join("table.md")).unwrap();
    assert!(
        table.contains("MOT-DETR-3D (a)") && table.contains("SORT (a)"),
        "{table}"
    );
    assert!(ev.join("hota_alpha_synthetic-random.png").is_file());

    // Bad input: a missing dataset, a damaged demo checkpoint.
    let out = xtask(&train_args(&dir.join("nope"), &dir.join("c"), &[]));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope"));
    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    for f in ["config.json", "best.json"] {
        std::fs::copy(a.join("best").join(f), broken.join(f)).unwrap();
    }
    std::fs::write(broken.join("model.bpk"), b"not weights").unwrap();
    let out = xtask(&[
        "demo",
        "--model",
        broken.to_str().unwrap(),
        "--out",
        dir.join("demo").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("damaged") && err.contains("RECIPE"), "{err}");
    std::fs::remove_file(broken.join("best.json")).unwrap();
    let out = xtask(&[
        "demo",
        "--model",
        broken.to_str().unwrap(),
        "--out",
        dir.join("demo").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("best.json"));
    // Weights damaged in place (same length, so Burnpack's checks pass) fail the checksum
    // written with them, in eval as in the demo, naming the file.
    let damaged = dir.join("damaged");
    std::fs::create_dir_all(&damaged).unwrap();
    for f in ["config.json", "best.json", "model.bpk", "checksums.sha256"] {
        std::fs::copy(a.join("best").join(f), damaged.join(f)).unwrap();
    }
    let mut bytes = std::fs::read(damaged.join("model.bpk")).unwrap();
    let at = bytes.len() - 8192;
    bytes[at..at + 4096].fill(0xFF);
    std::fs::write(damaged.join("model.bpk"), &bytes).unwrap();
    let out = xtask(&[
        "eval",
        "--model",
        damaged.to_str().unwrap(),
        "--data",
        test.to_str().unwrap(),
        "--experiment",
        "synthetic-random",
        "--reps",
        "1",
        "--len",
        "4",
        "--out",
        dir.join("eval-damaged").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("model.bpk") && err.contains("damaged"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The README's first command on the shipped checkpoint (fewer views to keep CI short): it
/// must load (older config files included) and produce the table, overlays and map.
#[test]
fn demo_runs_on_the_shipped_checkpoint() {
    let dir = tmp("demo-shipped");
    let out = xtask(&[
        "demo",
        "--out",
        dir.to_str().unwrap(),
        "--views",
        "12",
        "--overlays",
        "2",
    ]);
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("MOT-DETR-3D"), "{stdout}");
    // It says which evaluation settings it ran: the shipped checkpoint's chosen ones.
    assert!(
        stdout.contains("evaluation settings from")
            && stdout.contains("eval-settings.json, chosen by")
            && stdout.contains("--min-score"),
        "{stdout}"
    );
    // The shipped checkpoint lists its digest: it loads verified, without a warning.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("loaded unverified"), "{stderr}");
    let overlays: Vec<_> = std::fs::read_dir(dir.join("overlays")).unwrap().collect();
    assert_eq!(overlays.len(), 2);
    let ply = std::fs::read(dir.join("motdetr-track/map.ply")).unwrap();
    assert!(ply.starts_with(b"ply\n"), "not a PLY file");
    assert!(dir.join(".motdetr-demo").is_file(), "no marker file");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A settings file that is not `eval`'s flags is refused before anything is written,
/// naming the file; `--paper-settings` runs without it.
#[test]
fn demo_refuses_a_bad_settings_file_naming_it() {
    let dir = tmp("demo-settings");
    std::fs::create_dir_all(&dir).unwrap();
    let out_dir = dir.join("out");
    let run = |settings: &Path, extra: &[&str]| {
        let mut a = vec![
            "demo",
            "--out",
            out_dir.to_str().unwrap(),
            "--views",
            "2",
            "--overlays",
            "1",
            "--settings",
            settings.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        xtask(&a)
    };
    for (name, text, says) in [
        ("broken.json", "{\"eval_flags\": [", "invalid JSON"),
        (
            "unknown.json",
            r#"{"eval_flags": ["--min-scor", "0.9"]}"#,
            "not valid",
        ),
        (
            "own.json",
            r#"{"eval_flags": ["--reps", "3"]}"#,
            "demo's own",
        ),
        (
            "nan.json",
            r#"{"eval_flags": ["--min-score", "NaN"]}"#,
            "min-score",
        ),
    ] {
        let f = dir.join(name);
        std::fs::write(&f, text).unwrap();
        let out = run(&f, &[]);
        assert_eq!(out.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(name) && err.contains(says), "{name}: {err}");
        assert!(!out_dir.exists(), "{name}: wrote {}", out_dir.display());
    }
    let missing = run(&dir.join("missing.json"), &[]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("missing.json"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `demo --out` never deletes what the demo did not write: a folder holding anything but
/// an earlier demo output (or a plain file) is refused before anything is touched; an
/// earlier output (its marker file) is replaced as a whole, and a temporary folder left by
/// a killed demo is cleaned up.
#[test]
fn demo_out_refuses_a_users_folder_and_replaces_only_its_own() {
    let dir = tmp("demo-out");
    let demo = |out: &Path| {
        xtask(&[
            "demo",
            "--out",
            out.to_str().unwrap(),
            "--views",
            "2",
            "--overlays",
            "1",
        ])
    };
    // The issue's case: a user's folder with a file and a subfolder.
    let user = dir.join("x");
    std::fs::create_dir_all(user.join("sub")).unwrap();
    std::fs::write(user.join("keep.txt"), b"mine").unwrap();
    let out = demo(&user);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("not an earlier demo output")
            && err.contains(".motdetr-demo")
            && err.contains("--overwrite"),
        "{err}"
    );
    assert_eq!(std::fs::read(user.join("keep.txt")).unwrap(), b"mine");
    assert!(user.join("sub").is_dir());
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&user), ["keep.txt", "sub"]);
    assert_eq!(names(&dir), ["x"], "something was left beside the folder");
    // The same through `--out .` from inside it.
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["demo", "--out", ".", "--views", "2", "--overlays", "1"])
        .current_dir(&user)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(names(&user), ["keep.txt", "sub"]);
    // A plain file.
    let file = dir.join("file");
    std::fs::write(&file, b"mine").unwrap();
    let out = demo(&file);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a folder"));
    assert_eq!(std::fs::read(&file).unwrap(), b"mine");

    // A new folder is written; a second run replaces it (stale files of the first run go),
    // after cleaning a temporary folder a killed demo left (it holds the marker).
    let fresh = dir.join("fresh");
    ok(&demo(&fresh));
    assert!(fresh.join(".motdetr-demo").is_file());
    std::fs::write(fresh.join("eval/stale.txt"), b"old").unwrap();
    let killed = dir.join(".fresh.demo-tmp");
    std::fs::create_dir_all(&killed).unwrap();
    std::fs::write(killed.join(".motdetr-demo"), b"").unwrap();
    let out = demo(&fresh);
    ok(&out);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("replaced the earlier demo output"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(!fresh.join("eval/stale.txt").exists());
    assert!(fresh.join("motdetr-track/map.ply").is_file());
    assert_eq!(names(&dir), ["file", "fresh", "x"]);
    // A temporary folder that is not the demo's is refused, not removed.
    std::fs::create_dir_all(&killed).unwrap();
    std::fs::write(killed.join("theirs.txt"), b"x").unwrap();
    let out = demo(&fresh);
    assert_eq!(out.status.code(), Some(2));
    assert!(killed.join("theirs.txt").is_file());
    std::fs::remove_dir_all(&killed).unwrap();

    // `--overwrite` into the user's folder adds the demo's files beside theirs, replaces
    // only an entry of the same name (their own `eval` folder) and leaves no marker, so a
    // later plain demo still refuses the folder.
    std::fs::create_dir_all(user.join("eval")).unwrap();
    std::fs::write(user.join("eval/theirs.txt"), b"x").unwrap();
    let u = user.to_str().unwrap();
    ok(&xtask(&[
        "demo",
        "--out",
        u,
        "--views",
        "2",
        "--overlays",
        "1",
        "--overwrite",
    ]));
    assert_eq!(std::fs::read(user.join("keep.txt")).unwrap(), b"mine");
    assert!(user.join("sub").is_dir());
    assert!(user.join("motdetr-track/map.ply").is_file());
    assert!(!user.join("eval/theirs.txt").exists());
    assert!(!user.join(".motdetr-demo").exists());
    assert_eq!(demo(&user).status.code(), Some(2));
    assert!(
        names(&dir).iter().all(|n| !n.starts_with('.')),
        "{:?}",
        names(&dir)
    );
}

/// `overfit-check` runs the documented command end to end (one epoch, 10 iterations and a
/// validation, here, so the target is missed and said to be), reuses its data on a second call and refuses to overwrite a run.
#[test]
fn overfit_check_runs_reports_and_refuses_an_existing_run() {
    let dir = tmp("overfit");
    let d = dir.to_str().unwrap();
    let out = xtask(&["overfit-check", "--out", d, "--stop-after", "10", "--json"]);
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let json: serde_json::Value =
        serde_json::from_str(&stdout[stdout.find('{').expect("a JSON object")..]).unwrap();
    assert_eq!(json["met"], false, "{json}");
    assert_eq!(json["last"]["iteration"], 10, "{json}");
    let map = json["last"]["map50"].as_f64().unwrap();
    assert!((0.0..0.9).contains(&map), "{json}");
    assert!(dir.join("data/dataset.json").exists());
    // The run folder exists now: a second check must not overwrite it.
    let again = xtask(&["overfit-check", "--out", d, "--stop-after", "10"]);
    assert_eq!(again.status.code(), Some(2));
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(err.contains("run") && err.contains("--resume"), "{err}");
    // With the run removed, the data is reused (not regenerated).
    let stamp = std::fs::metadata(dir.join("data/dataset.json"))
        .unwrap()
        .modified()
        .unwrap();
    std::fs::remove_dir_all(dir.join("run")).unwrap();
    let out = xtask(&[
        "overfit-check",
        "--out",
        d,
        "--stop-after",
        "10",
        "--target",
        "0",
    ]);
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("target mAP@0.5 >= 0 met at iteration 10"),
        "{stdout}"
    );
    let stamp2 = std::fs::metadata(dir.join("data/dataset.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(stamp, stamp2, "data regenerated");
    let bad = xtask(&["overfit-check", "--out", d, "--minutes", "0"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--minutes"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The issue's overfitting check: `tiny-3d` memorises 8 views to mAP@0.5 >= 0.9 within
/// 10 minutes. Long and timing-dependent (10 min on 2 cores), hence ignored:
/// `cargo test --release -p xtask --test train_cli -- --ignored overfit`.
#[test]
#[ignore]
fn overfit_check_reaches_the_target_in_ten_minutes() {
    let dir = tmp("overfit-full");
    let out = xtask(&["overfit-check", "--out", dir.to_str().unwrap(), "--json"]);
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let json: serde_json::Value =
        serde_json::from_str(&stdout[stdout.find('{').expect("a JSON object")..]).unwrap();
    assert_eq!(json["met"], true, "{json}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `bench-model --backend` names the backend it cannot use instead of timing another one.
#[test]
fn bench_model_rejects_unknown_or_unbuilt_backends() {
    let rejected = |backend: &str| {
        let out = xtask(&[
            "bench-model",
            "--backend",
            backend,
            "--runs",
            "1",
            "--warmup",
            "0",
        ]);
        assert!(!out.status.success(), "--backend {backend} was accepted");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = rejected("cuda");
    assert!(
        err.contains("cuda") && err.contains("flex, ndarray, wgpu"),
        "{err}"
    );
    if !cfg!(feature = "gpu") {
        let err = rejected("wgpu");
        assert!(err.contains("gpu"), "{err}");
    }
    // Flags that cannot be timed are refused before the first case runs (the forwards take
    // minutes): no timed run (was one in silence), an unknown training case (was found
    // after every forward), an unknown preset after a known one.
    for (args, want) in [
        (&["--runs", "0"][..], "--runs must be at least 1"),
        (
            &["--train", "tiny-2d", "--train", "tiny-4d"][..],
            "--train tiny-4d: known cases are paper-3d, tiny-3d, tiny-2d",
        ),
        (
            &["--preset", "tiny-2d", "--preset", "paper-4d", "--no-train"][..],
            "paper-4d",
        ),
    ] {
        let mut a = vec!["bench-model", "--warmup", "0"];
        a.extend(args);
        let out = xtask(&a);
        assert_eq!(out.status.code(), Some(2), "{a:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{err}");
        assert!(
            out.stdout.is_empty(),
            "nothing was timed: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
}

/// `train --devices`: each batch cut over a device list (two shards on flex: gradient
/// accumulation), a hardware choice that a resumed run may change; a list with more devices
/// than a batch has images is refused before anything is written.
#[test]
fn train_devices_splits_each_batch_over_a_device_list() {
    let dir = tmp("devices");
    let data = dir.join("data");
    generate(&data, "0");
    let two = dir.join("two");
    let out = xtask(&train_args(
        &data,
        &two,
        &["--devices", "flex:2", "--stop-after", "1"],
    ));
    ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("data-parallel over 2 devices"));
    let run = std::fs::read_to_string(two.join("run.json")).unwrap();
    assert!(!run.contains("\"devices\""), "{run}");
    // Resumed on the single default device, then on two again.
    ok(&xtask(&[
        "train",
        "--out",
        two.to_str().unwrap(),
        "--resume",
        "--stop-after",
        "2",
    ]));
    ok(&xtask(&[
        "train",
        "--out",
        two.to_str().unwrap(),
        "--resume",
        "--devices",
        "flex:2",
    ]));
    let log = std::fs::read_to_string(two.join("log.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + 2 * 2, "{log}");
    let totals: Vec<f64> = log
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
        .collect();
    assert!(totals.iter().all(|t| t.is_finite()), "{totals:?}");

    let bad = dir.join("bad");
    let out = xtask(&train_args(&data, &bad, &["--devices", "flex:3"]));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--devices flex:3") && err.contains("--batch-size 2"),
        "{err}"
    );
    assert!(!bad.exists());
    let out = xtask(&train_args(&data, &bad, &["--devices", "tpu"]));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--devices tpu"));
    assert!(!bad.exists());
}

/// `train --preset fairmot-tiny`: the same data, batches and schedule flags as MOT-DETR's
/// runs; stopped and resumed it gives the uninterrupted run's losses; MOT-DETR's own flags
/// are refused by name before anything is written; its run feeds `eval --model`, which
/// records the network in the detections file and gives it a `FairMOT (<label>)` row
/// (tracked by JDE) in Tables 3 and 6.
#[test]
fn fairmot_tiny_trains_resumes_and_gets_its_eval_rows() {
    let dir = tmp("fairmot");
    let data = dir.join("data");
    generate(&data, "0");
    let args = |out: &Path, extra: &[&str]| -> Vec<String> {
        let mut a = train_args(&data, out, extra);
        a[2] = "fairmot-tiny".into();
        a
    };
    let fa = dir.join("fa");
    let out = xtask(&args(&fa, &["--lr-steps", "2"]));
    ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("fairmot-tiny"));
    let fb = dir.join("fb");
    ok(&xtask(&args(
        &fb,
        &["--lr-steps", "2", "--stop-after", "1"],
    )));
    let b = fb.to_str().unwrap();
    ok(&xtask(&[
        "train",
        "--out",
        b,
        "--resume",
        "--max-minutes",
        "10",
    ]));
    assert_eq!(losses_csv(&fa).len(), 1 + 2 * 2, "2 epochs x 2 batches");
    assert!(
        losses_csv(&fa)[0].contains("heatmap,size,offset,id"),
        "{:?}",
        losses_csv(&fa)
    );
    assert_eq!(
        losses_csv(&fa),
        losses_csv(&fb),
        "resumed run's losses differ"
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fa.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["model"]["network"], "fairmot");
    assert_eq!(run["train"]["lr_steps"], serde_json::json!([2]));
    // MOT-DETR's settings are refused for FairMOT, by flag, with nothing written.
    let bad = dir.join("bad");
    let out = xtask(&args(
        &bad,
        &["--queries", "5", "--aux-loss", "--residual-init", "zero"],
    ));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--queries")
            && err.contains("--aux-loss")
            && err.contains("--residual-init")
            && err.contains("FairMOT"),
        "{err}"
    );
    assert!(!bad.exists());

    let test = dir.join("test");
    generate(&test, "2");
    let ev = dir.join("eval");
    let (model, test, out) = (
        fa.to_str().unwrap(),
        test.to_str().unwrap(),
        ev.to_str().unwrap(),
    );
    ok(&xtask(&[
        "eval",
        "--model",
        model,
        "--data",
        test,
        "--experiment",
        "synthetic-random",
        "--reps",
        "2",
        "--len",
        "4",
        "--seed",
        "1",
        "--pose-noise",
        "0.05",
        "--out",
        out,
    ]));
    let dets: serde_json::Value =
        serde_json::from_slice(&std::fs::read(ev.join("detections/fa.json")).unwrap()).unwrap();
    assert_eq!(
        (&dets["network"], &dets["input"]),
        (&"fairmot".into(), &"2d".into())
    );
    assert_eq!(dets["views"].as_object().unwrap().len(), 8);
    for table in ["table.md", "pose_noise.md"] {
        let text = std::fs::read_to_string(ev.join(table)).unwrap();
        assert!(text.contains("| FairMOT (fa) |"), "{table}: {text}");
    }
}

/// `params` counts FairMOT's presets by part (the hand count of `fairmot::params`' test) and
/// refuses a transformer setting for them.
#[test]
fn params_counts_fairmot_presets_by_part() {
    let out = xtask(&["params", "--preset", "fairmot-34", "--json"]);
    ok(&out);
    let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(c["backbone"], 21_284_672);
    assert_eq!(c["network"], 26_384_839);
    let tiny = xtask(&["params", "--preset", "fairmot-tiny"]);
    ok(&tiny);
    assert!(String::from_utf8_lossy(&tiny.stdout).contains("neck"));
    let bad = xtask(&["params", "--preset", "fairmot-34", "--layers", "3"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--layers"));
    // Settings training refuses are refused here too, naming the flag: FairMOT's classifier
    // needs 3 identities, a transformer at most MAX_LAYERS (64) layers.
    for (args, want) in [
        (
            &["--preset", "fairmot-tiny", "--num-ids", "2"][..],
            "--num-ids 2 < 3",
        ),
        (
            &["--preset", "tiny-2d", "--layers", "65"][..],
            "--layers 65 is not in [1, 64]",
        ),
        (
            &["--preset", "paper-3d", "--layers", "100000000"][..],
            "--layers 100000000 is not in [1, 64]",
        ),
    ] {
        let mut a = vec!["params"];
        a.extend(args);
        let bad = xtask(&a);
        assert_eq!(bad.status.code(), Some(2));
        let err = String::from_utf8_lossy(&bad.stderr);
        assert!(err.contains(want), "{err}");
    }
    ok(&xtask(&["params", "--preset", "tiny-2d", "--layers", "64"]));
}

/// A backbone of ResNet34's depth trained from scratch is warned about at the settings under
/// which the ResNet-34-like tiny-3d did not learn (Kaiming init, or a backbone learning rate
/// above a tenth), and not with both of the settings that made it learn, nor at ResNet18's.
#[test]
fn a_deep_backbone_from_scratch_is_warned_about_at_the_settings_that_did_not_learn() {
    let dir = tmp("deep-backbone");
    let data = dir.join("data");
    generate(&data, "0");
    let deep = [
        "--backbone",
        "34",
        "--backbone-width",
        "4",
        "--stop-after",
        "1",
    ];
    let cases: [(&str, &[&str], bool); 4] = [
        ("kaiming", &[], true),
        (
            "fast",
            &["--residual-init", "zero", "--backbone-lr-factor", "1"],
            true,
        ),
        ("both", &["--residual-init", "zero"], false),
        ("r18", &["--backbone", "18"], false),
    ];
    for (name, extra, warned) in cases {
        let mut flags: Vec<&str> = if name == "r18" {
            vec!["--backbone-width", "4", "--stop-after", "1"]
        } else {
            deep.to_vec()
        };
        flags.extend_from_slice(extra);
        let out = xtask(&train_args(&data, &dir.join(name), &flags));
        ok(&out);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(
            stdout.contains("16-block backbone trained from scratch"),
            warned,
            "{name}: {stdout}"
        );
    }
}

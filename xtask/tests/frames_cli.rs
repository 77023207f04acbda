//! Per-source frames and limits through `train`: a synthetic (plant-frame) and a robot-grid
//! (robot-base-frame) dataset each give their views their own limits, recorded per source
//! in run.json; `--limits` is for datasets that record no frame (with a warning), refused
//! when it contradicts one that does; a resumed run refuses data whose limits changed.
#![cfg(feature = "model")]

use std::path::Path;
use std::process::Output;

use serde_json::Value;

mod common;
use common::{ok, xtask};

fn generate(dir: &Path, camera: &str) {
    ok(&xtask(&[
        "generate",
        "--plants",
        "2",
        "--views",
        "4",
        "--out",
        dir.to_str().unwrap(),
        "--seed",
        "8",
        "--camera",
        camera,
        "--width",
        "96",
        "--height",
        "64",
        "--test-plants",
        "0",
        "--val-fraction",
        "0.25",
        "--no-pcd",
        "--background-plants",
        "0",
    ]));
}

fn train(data: &Path, real: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "train",
        "--preset",
        "tiny-3d",
        "--data",
        data.to_str().unwrap(),
        "--real",
        real.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--epochs",
        "1",
        "--batch-size",
        "2",
        "--sizes",
        "64x96",
        "--seed",
        "2",
        "--checkpoint-every",
        "1",
        "--stop-after",
        "1",
    ];
    args.extend(extra);
    xtask(&args)
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn limits(run: &Value, source: usize) -> Value {
    run["sources"][source]["normalisation"]["limits"].clone()
}

#[test]
fn each_training_source_is_normalised_by_its_own_frame() {
    let dir = common::scratch("frames-cli", "all");
    let (synth, robot) = (dir.join("synth"), dir.join("robot"));
    generate(&synth, "random");
    generate(&robot, "robot");
    assert_eq!(
        json(&synth.join("dataset.json"))["world_frame"]["frame"],
        "plant"
    );
    assert_eq!(
        json(&robot.join("dataset.json"))["world_frame"]["frame"],
        "robot_base"
    );

    let run = dir.join("run");
    let stdout = ok(&train(&synth, &robot, &run, &[]));
    assert!(!stdout.contains("records no world frame"), "{stdout}");
    let spec = json(&run.join("run.json"));
    assert_eq!(limits(&spec, 0)["abs_y"], false, "{spec}");
    assert_eq!(limits(&spec, 0)["z"][1], 2.26342, "synthetic limits");
    assert_eq!(limits(&spec, 1)["abs_y"], true, "{spec}");
    assert_eq!(limits(&spec, 1)["z"][1], 1.5, "real limits");
    ok(&xtask(&[
        "train",
        "--out",
        run.to_str().unwrap(),
        "--resume",
        "--stop-after",
        "2",
    ]));

    // --limits naming other limits than a dataset records: refused, naming the dataset.
    let out = train(&synth, &robot, &dir.join("conflict"), &["--limits", "real"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--limits") && err.contains("synth"), "{err}");
    assert!(!dir.join("conflict").join("run.json").exists());

    // A dataset written before datasets recorded their frame: --limits (default synthetic)
    // with a warning.
    let old = dir.join("old-robot");
    copy_dir(&robot, &old);
    let manifest = old.join("dataset.json");
    let mut m = json(&manifest);
    m.as_object_mut().unwrap().remove("world_frame");
    std::fs::write(&manifest, m.to_string()).unwrap();
    let run_old = dir.join("run-old");
    let stdout = ok(&train(&synth, &old, &run_old, &[]));
    assert!(
        stdout.contains("records no world frame") && stdout.contains("old-robot"),
        "{stdout}"
    );
    let spec = json(&run_old.join("run.json"));
    assert_eq!(limits(&spec, 1), limits(&spec, 0), "the synthetic default");
    // Its data now records other limits: resuming refuses it.
    m["world_frame"] = json(&robot.join("dataset.json"))["world_frame"].clone();
    std::fs::write(&manifest, m.to_string()).unwrap();
    let out = xtask(&["train", "--out", run_old.to_str().unwrap(), "--resume"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("old-robot") && err.contains("trained with the limits"),
        "{err}"
    );
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap();
        }
    }
}

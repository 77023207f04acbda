//! `xtask import`: a sample in the authors' layout, written here from a generated robot-grid
//! set (COCO with only the authors' fields, `seq` per sequence; PCDs with the image rows in
//! WIDTH and the pose in VIEWPOINT; no PNG, no camera files), imports, and the imported set
//! trains and evaluates with the same commands as the generated one. `--out` follows
//! `generate`'s convention.
#![cfg(feature = "model")]

use std::path::Path;

use motdetr_data::{Dataset, LayoutHint, PcdEncoding, PcdLayout, read_pcd, write_pcd};
use serde_json::{Value, json};

mod common;
use common::{ok, xtask};

/// The authors' layout of the generated set `from`, in `to`.
fn authors_layout(from: &Path, to: &Path) {
    let ds = Dataset::open(from).unwrap();
    std::fs::create_dir_all(to.join("clouds")).unwrap();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for i in 0..ds.len() {
        let im = ds.image(i);
        let name = ds.name(i);
        let pcd = read_pcd(
            &from.join(im.pcd_file.as_ref().unwrap()),
            LayoutHint::Auto {
                image_width: im.width,
                image_height: im.height,
            },
        )
        .unwrap();
        write_pcd(
            &to.join("clouds").join(format!("{name}.pcd")),
            &pcd.cloud,
            pcd.rgb.as_ref(),
            pcd.viewpoint,
            PcdEncoding::Binary,
            PcdLayout::RowsInWidthRowMajor,
        )
        .unwrap();
        // The authors' `seq` names the sequence (a plant at one distance). It is an
        // annotation field; a view without tomatoes carries it on its image entry, as the
        // import asks (it leaves out, and counts, views whose sequence is unknown).
        let seq = im.seq.as_ref().unwrap().to_string();
        let mut image = json!({"id": im.id, "file_name": format!("clouds/{name}.png"),
                               "width": im.width, "height": im.height});
        if ds.annotations(i).next().is_none() {
            image["seq"] = seq.clone().into();
        }
        images.push(image);
        for a in ds.annotations(i) {
            annotations.push(json!({"id": a.id, "image_id": a.image_id, "category_id": 1,
                                    "bbox": a.bbox, "area": a.area, "iscrowd": 0,
                                    "seq": seq, "track_id": a.track_id}));
        }
    }
    let coco = json!({"images": images, "annotations": annotations,
                      "categories": [{"id": 1, "name": "tomato"}]});
    std::fs::write(to.join("annotations.json"), coco.to_string()).unwrap();
    let cam: Value = serde_json::from_slice(
        &std::fs::read(from.join(ds.image(0).camera_file.as_ref().unwrap())).unwrap(),
    )
    .unwrap();
    std::fs::write(to.join("intrinsics.json"), cam["intrinsics"].to_string()).unwrap();
}

#[test]
fn an_imported_set_trains_and_evaluates_like_a_generated_one() {
    let dir = common::scratch("import-cli", "all");
    let generated = dir.join("generated");
    ok(&xtask(&[
        "generate",
        "--plants",
        "2",
        "--views",
        "8",
        "--out",
        generated.to_str().unwrap(),
        "--seed",
        "6",
        "--camera",
        "robot",
        "--width",
        "96",
        "--height",
        "64",
        "--test-plants",
        "1",
        "--val-fraction",
        "0.25",
        "--background-plants",
        "0",
    ]));
    let authors = dir.join("authors");
    authors_layout(&generated, &authors);
    let imported = dir.join("imported");
    let import = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "import",
            "--from",
            authors.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--test-plants",
            "2",
            "--val-fraction",
            "0.25",
            "--seed",
            "1",
        ];
        args.extend(extra);
        xtask(&args)
    };
    let stdout = ok(&import(&imported, &[]));
    assert!(
        stdout.contains("views:        16")
            && stdout.contains("4 sequences")
            && !stdout.contains("left out"),
        "{stdout}"
    );
    let ds = Dataset::open(&imported).unwrap();
    assert_eq!(
        ds.world_frame(),
        Some(&motdetr_data::WorldFrame::REAL_ROBOT_BASE)
    );
    let gen_ds = Dataset::open(&generated).unwrap();
    // Same views, poses, clouds and boxes as the set they came from.
    for i in 0..gen_ds.len() {
        let (a, b) = (
            gen_ds.view(i).unwrap(),
            ds.view_by_name(&gen_ds.name(i)).unwrap(),
        );
        assert_eq!(a.pose, b.pose);
        assert_eq!(a.rgb, b.rgb, "{}", gen_ds.name(i));
        let boxes = |v: &motdetr_data::ViewRecord| -> Vec<_> {
            v.annotations.iter().map(|x| (x.track_id, x.bbox)).collect()
        };
        assert_eq!(boxes(&a), boxes(&b));
        let (ca, cb) = (a.cloud.unwrap(), b.cloud.unwrap());
        assert!(
            ca.points()
                .iter()
                .zip(cb.points())
                .all(|(p, q)| p == q || (p[2].is_nan() && q[2].is_nan()))
        );
    }

    // --out is refused when not empty, replaced with --overwrite (generate's convention).
    let out = import(&imported, &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--overwrite"));
    ok(&import(&imported, &["--overwrite"]));
    // --overwrite never replaces the source, nor a folder that is not a dataset.
    for not_ours in [&authors, &dir.to_path_buf()] {
        let out = import(not_ours, &["--overwrite"]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("holds the source folder"), "{err}");
        assert!(authors.join("annotations.json").is_file());
    }
    // A missing piece is named: the PCD of one image.
    std::fs::remove_file(
        authors
            .join("clouds")
            .join(format!("{}.pcd", gen_ds.name(3))),
    )
    .unwrap();
    let out = import(&dir.join("broken"), &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("images[3].file_name") && err.contains(".pcd"),
        "{err}"
    );
    assert!(!dir.join("broken").exists());

    // The same train and eval commands on both sets.
    for (set, label) in [(&generated, "gen"), (&imported, "imp")] {
        let run = dir.join(format!("run-{label}"));
        ok(&xtask(&[
            "train",
            "--preset",
            "tiny-3d",
            "--data",
            set.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
            "--epochs",
            "1",
            "--batch-size",
            "2",
            "--sizes",
            "64x96",
            "--seed",
            "3",
            "--checkpoint-every",
            "1",
            "--stop-after",
            "2",
        ]));
        let ev = dir.join(format!("eval-{label}"));
        ok(&xtask(&[
            "eval",
            "--model",
            run.to_str().unwrap(),
            "--data",
            set.to_str().unwrap(),
            "--experiment",
            "real-random",
            "--reps",
            "1",
            "--len",
            "3",
            "--seed",
            "1",
            "--out",
            ev.to_str().unwrap(),
        ]));
        let table = std::fs::read_to_string(ev.join("table.md")).unwrap();
        assert!(
            table.contains(&format!("MOT-DETR-3D (run-{label})")),
            "{table}"
        );
    }
}

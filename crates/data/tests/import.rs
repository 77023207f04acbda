//! `motdetr_data::import`: a small sample in the authors' layout (COCO with `seq` /
//! `track_id`, PCD files with the image rows in WIDTH and the pose in VIEWPOINT, an
//! intrinsics file) imports into a dataset that reads back exactly; every missing or
//! inconsistent piece is an error naming the file and the field; `out` is written
//! atomically, never over a non-empty folder without `overwrite`, and with it only over an
//! earlier dataset, never over the source.

use std::path::{Path, PathBuf};

use motdetr_data::{
    Dataset, ImportOptions, PcdEncoding, PcdLayout, RgbImage, SeqId, Split, WorldFrame,
    import_authors_layout, write_pcd,
};
use motdetr_geometry::{CameraPose, Intrinsics, OrganisedCloud};
use nalgebra::{Point3, Vector3};
use serde_json::{Value, json};

const W: u32 = 16;
const H: u32 = 12;

/// The sample: 2 plants x 3 views, each plant one sequence (`seq` 10 and 20, as integers
/// like the authors' files), 2 tomatoes per view; PCD colours only (no PNG files).
struct Sample {
    dir: PathBuf,
    coco: Value,
}

fn pose(plant: usize, view: usize) -> CameraPose {
    let eye = Point3::new(0.1 * view as f64 - 0.1, 0.2, 0.5 + 0.3 * plant as f64);
    CameraPose::look_at(eye, eye + Vector3::y(), Vector3::z()).unwrap()
}

fn cloud(plant: usize, view: usize) -> (OrganisedCloud, RgbImage) {
    let points = (0..W * H)
        .map(|i| {
            let (row, col) = ((i / W) as f32, (i % W) as f32);
            if (i + view as u32) % 13 == 0 {
                [f32::NAN; 3]
            } else {
                // a tilted plane 0.4-0.5 m in front of the camera
                let z = 0.4 + 0.01 * row + 0.002 * plant as f32;
                [(col - 7.5) * z / 20.0, (row - 5.5) * z / 20.0, z]
            }
        })
        .collect();
    let rgb = (0..W * H * 3)
        .map(|i| (i as usize * 7 + plant * 31 + view * 3) as u8)
        .collect();
    (
        OrganisedCloud::new(W as usize, H as usize, points).unwrap(),
        RgbImage::new(W, H, rgb).unwrap(),
    )
}

fn write_sample(dir: &Path) -> Sample {
    std::fs::create_dir_all(dir.join("clouds")).unwrap();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for plant in 0..2 {
        for view in 0..3 {
            let id = 1 + plant * 3 + view;
            let name = format!("p{plant}_v{view}");
            let (c, rgb) = cloud(plant, view);
            write_pcd(
                &dir.join("clouds").join(format!("{name}.pcd")),
                &c,
                Some(&rgb),
                pose(plant, view).to_viewpoint(),
                PcdEncoding::Binary,
                PcdLayout::RowsInWidthRowMajor,
            )
            .unwrap();
            images.push(json!({"id": id, "file_name": format!("clouds/{name}.png"),
                               "width": W, "height": H}));
            for k in 0..2 {
                annotations.push(json!({
                    "id": annotations.len() + 1, "image_id": id, "category_id": 1,
                    "bbox": [1.0 + 6.0 * k as f64, 2.0, 4.0, 5.0], "area": 20.0, "iscrowd": 0,
                    "seq": 10 * (plant + 1), "track_id": 1 + k + view % 2
                }));
            }
        }
    }
    let coco = json!({"images": images, "annotations": annotations,
                      "categories": [{"id": 1, "name": "tomato"}]});
    std::fs::write(dir.join("annotations.json"), coco.to_string()).unwrap();
    std::fs::write(
        dir.join("intrinsics.json"),
        json!({"fx": 20.0, "fy": 20.0, "cx": 7.5, "cy": 5.5, "width": W, "height": H}).to_string(),
    )
    .unwrap();
    Sample {
        dir: dir.to_path_buf(),
        coco,
    }
}

impl Sample {
    fn rewrite_coco(&self, edit: impl FnOnce(&mut Value)) {
        let mut coco = self.coco.clone();
        edit(&mut coco);
        std::fs::write(self.dir.join("annotations.json"), coco.to_string()).unwrap();
    }
}

fn options() -> ImportOptions {
    ImportOptions {
        test_plants: 1,
        val_fraction: 0.34,
        seed: 4,
        ..ImportOptions::default()
    }
}

#[test]
fn the_authors_layout_imports_and_reads_back_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    write_sample(&tmp.path().join("authors"));
    let out = tmp.path().join("imported");
    let s =
        import_authors_layout(&tmp.path().join("authors"), &out, &options(), &|_, _| {}).unwrap();
    assert_eq!(
        (s.views, s.annotations, s.plants, s.sequences),
        (6, 12, 2, 2)
    );
    assert_eq!(
        s.tomatoes,
        2 * 3,
        "track ids 1..=3 in each of two sequences"
    );
    assert!(
        s.intrinsics_from.ends_with("intrinsics.json"),
        "{}",
        s.intrinsics_from
    );
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.world_frame(), Some(&WorldFrame::REAL_ROBOT_BASE));
    assert_eq!(ds.len(), 6);
    let test: Vec<_> = (0..6).filter(|&i| ds.split(i) == Split::Test).collect();
    assert_eq!(test.len(), 3, "one whole test plant");
    assert!((0..6).any(|i| ds.split(i) == Split::Val));
    for plant in 0..2 {
        for view in 0..3 {
            let v = ds.view_by_name(&format!("p{plant}_v{view}")).unwrap();
            let (c, rgb) = cloud(plant, view);
            assert_eq!(v.pose, pose(plant, view), "VIEWPOINT is the pose");
            assert_eq!(
                v.intrinsics,
                Intrinsics::new(20.0, 20.0, 7.5, 5.5, W, H).unwrap()
            );
            assert_eq!(v.rgb, rgb, "colours from the PCD");
            let got = v.cloud.as_ref().expect("the PCD is kept");
            for (a, b) in got.points().iter().zip(c.points()) {
                assert!(a == b || (a[0].is_nan() && b[0].is_nan()), "{a:?} vs {b:?}");
            }
            let seq = SeqId::Int(10 * (plant as i64 + 1));
            assert_eq!(v.seq, Some(seq.clone()));
            assert_eq!(v.plant, seq.to_string());
            assert_eq!(
                v.frame,
                Some(view as u32),
                "rank by image id in the sequence"
            );
            assert_eq!(v.capture, Some(motdetr_data::CaptureKind::RobotPath));
            let ids: Vec<i64> = v.annotations.iter().map(|a| a.track_id).collect();
            assert_eq!(ids, vec![1 + view as i64 % 2, 2 + view as i64 % 2]);
            assert!(v.annotations.iter().all(|a| a.seq == Some(seq.clone())));
        }
    }
    // No temporary folder is left beside the output.
    let left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left.len(), 2, "{left:?}");
}

#[test]
fn out_is_refused_when_not_empty_and_replaced_whole_with_overwrite() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("mine.txt"), b"mine").unwrap();
    let err = import_authors_layout(&sample.dir, &out, &options(), &|_, _| {}).unwrap_err();
    assert!(err.to_string().contains("not empty"), "{err}");
    assert_eq!(std::fs::read(out.join("mine.txt")).unwrap(), b"mine");
    // With overwrite, a folder that is not a dataset is still refused.
    let opts = ImportOptions {
        overwrite: true,
        ..options()
    };
    let err = import_authors_layout(&sample.dir, &out, &opts, &|_, _| {}).unwrap_err();
    assert!(err.to_string().contains("is not a dataset"), "{err}");
    assert_eq!(std::fs::read(out.join("mine.txt")).unwrap(), b"mine");
    // An earlier dataset is replaced whole; a failing import leaves it as it was.
    std::fs::remove_dir_all(&out).unwrap();
    import_authors_layout(&sample.dir, &out, &options(), &|_, _| {}).unwrap();
    std::fs::write(out.join("mine.txt"), b"mine").unwrap();
    std::fs::remove_file(sample.dir.join("clouds/p1_v2.pcd")).unwrap();
    assert!(import_authors_layout(&sample.dir, &out, &opts, &|_, _| {}).is_err());
    assert_eq!(std::fs::read(out.join("mine.txt")).unwrap(), b"mine");
    let sample = write_sample(&sample.dir);
    import_authors_layout(&sample.dir, &out, &opts, &|_, _| {}).unwrap();
    assert!(
        !out.join("mine.txt").exists(),
        "the folder is replaced whole"
    );
    assert_eq!(Dataset::open(&out).unwrap().len(), 6);
    let left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left.len(), 2, "no temporary folder is left: {left:?}");
}

#[test]
fn overwrite_never_replaces_the_source() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    let opts = ImportOptions {
        overwrite: true,
        ..options()
    };
    // The source itself, the folder that holds it, and that folder by a path without a
    // folder name of its own.
    for out in [
        sample.dir.clone(),
        tmp.path().to_path_buf(),
        sample.dir.join(".."),
    ] {
        let err = import_authors_layout(&sample.dir, &out, &opts, &|_, _| {}).unwrap_err();
        assert!(err.to_string().contains("holds the source folder"), "{err}");
        assert!(sample.dir.join("annotations.json").is_file());
        assert!(sample.dir.join("clouds/p0_v0.pcd").is_file());
    }
    // A dataset inside the source folder is fine: nothing of the source is replaced.
    let inside = sample.dir.join("imported");
    import_authors_layout(&sample.dir, &inside, &opts, &|_, _| {}).unwrap();
    assert_eq!(Dataset::open(&inside).unwrap().len(), 6);
}

#[test]
fn the_tomato_category_becomes_category_1_and_other_classes_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    let out = tmp.path().join("out");
    // The source's only category, whatever its id.
    sample.rewrite_coco(|c| {
        c["categories"] = json!([{"id": 0, "name": "fruit"}]);
        for a in c["annotations"].as_array_mut().unwrap() {
            a["category_id"] = 0.into();
        }
    });
    import_authors_layout(&sample.dir, &out, &options(), &|_, _| {}).unwrap();
    let ds = Dataset::open(&out).unwrap();
    let v = ds.view(0).unwrap();
    assert!(!v.annotations.is_empty());
    assert!(v.annotations.iter().all(|a| a.category_id == 1));
    std::fs::remove_dir_all(&out).unwrap();
    // Two classes: the one named tomato is kept, an annotation of the other is named.
    sample.rewrite_coco(|c| {
        c["categories"] = json!([{"id": 3, "name": "Tomato"}, {"id": 4, "name": "peduncle"}]);
        for a in c["annotations"].as_array_mut().unwrap() {
            a["category_id"] = 3.into();
        }
        c["annotations"][7]["category_id"] = 4.into();
    });
    let err = error_of(&sample, &out);
    assert!(
        err.contains("annotations[7].category_id") && err.contains("not the tomato category (3)"),
        "{err}"
    );
    // Several classes and none is the tomato.
    sample.rewrite_coco(|c| {
        c["categories"] = json!([{"id": 1, "name": "leaf"}, {"id": 2, "name": "stem"}]);
    });
    let err = error_of(&sample, &out);
    assert!(
        err.contains("categories") && err.contains("none named `tomato`"),
        "{err}"
    );
}

#[test]
fn crowd_regions_empty_boxes_and_names_equal_but_for_case_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    let out = tmp.path().join("out");
    sample.rewrite_coco(|c| c["annotations"][9]["iscrowd"] = 1.into());
    let err = error_of(&sample, &out);
    assert!(err.contains("annotations[9].iscrowd"), "{err}");
    // A box the COCO reader accepts (w = 0) but that holds no tomato, named by its index
    // in the file.
    sample.rewrite_coco(|c| c["annotations"][10]["bbox"] = json!([1.0, 2.0, 0.0, 5.0]));
    let err = error_of(&sample, &out);
    assert!(
        err.contains("annotations[10].bbox") && err.contains("no area"),
        "{err}"
    );
    sample.rewrite_coco(|c| c["images"][1]["file_name"] = "clouds/P0_V0.png".into());
    let err = error_of(&sample, &out);
    assert!(
        err.contains("images[1].file_name") && err.contains("images[0]'s"),
        "{err}"
    );
}

#[test]
fn plants_taken_from_sequences_are_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    let out = tmp.path().join("out");
    let s = import_authors_layout(&sample.dir, &out, &options(), &|_, _| {}).unwrap();
    assert!(
        s.plants_from_sequences,
        "the sample's images carry no `plant`"
    );
    std::fs::remove_dir_all(&out).unwrap();
    // Both sequences are one plant's: one plant, and it cannot be a test plant beside a
    // train plant, so no test plants are asked for.
    sample.rewrite_coco(|c| {
        for im in c["images"].as_array_mut().unwrap() {
            im["plant"] = "p".into();
        }
    });
    let opts = ImportOptions {
        test_plants: 0,
        ..options()
    };
    let s = import_authors_layout(&sample.dir, &out, &opts, &|_, _| {}).unwrap();
    assert!(!s.plants_from_sequences);
    assert_eq!((s.plants, s.sequences), (1, 2));
}

/// Runs an import of the (edited) sample and returns the error text.
fn error_of(sample: &Sample, out: &Path) -> String {
    let err = import_authors_layout(&sample.dir, out, &options(), &|_, _| {})
        .expect_err("the import must fail");
    assert!(!out.exists(), "a failed import writes nothing at --out");
    err.to_string()
}

#[test]
fn a_missing_pcd_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    std::fs::remove_file(sample.dir.join("clouds/p1_v0.pcd")).unwrap();
    let err = error_of(&sample, &tmp.path().join("out"));
    assert!(
        err.contains("annotations.json")
            && err.contains("images[3].file_name")
            && err.contains("p1_v0.pcd"),
        "{err}"
    );
}

#[test]
fn a_bad_pose_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    let (c, rgb) = cloud(0, 1);
    let path = sample.dir.join("clouds/p0_v1.pcd");
    for (viewpoint, says) in [
        ([0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0], "zero length"),
        ([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], "no camera pose"),
    ] {
        write_pcd(
            &path,
            &c,
            Some(&rgb),
            viewpoint,
            PcdEncoding::Ascii,
            PcdLayout::Transposed,
        )
        .unwrap();
        let err = error_of(&sample, &tmp.path().join("out"));
        assert!(
            err.contains("p0_v1.pcd") && err.contains("VIEWPOINT") && err.contains(says),
            "{err}"
        );
    }
}

#[test]
fn an_annotation_of_a_missing_image_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    sample.rewrite_coco(|c| c["annotations"][5]["image_id"] = 99.into());
    let err = error_of(&sample, &tmp.path().join("out"));
    assert!(
        err.contains("annotations.json")
            && err.contains("annotations[5].image_id")
            && err.contains("no image with id 99"),
        "{err}"
    );
    // An image whose file is gone and whose PCD is gone too: no colours, no cloud.
    sample.rewrite_coco(|c| c["images"][4]["file_name"] = "clouds/gone.png".into());
    let err = error_of(&sample, &tmp.path().join("out"));
    assert!(
        err.contains("images[4].file_name") && err.contains("gone"),
        "{err}"
    );
}

#[test]
fn inconsistent_sequence_ids_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    // Two annotations of image 1 in different sequences.
    sample.rewrite_coco(|c| c["annotations"][1]["seq"] = 20.into());
    let err = error_of(&sample, &tmp.path().join("out"));
    assert!(
        err.contains("annotations[1].seq") && err.contains("one image belongs to one sequence"),
        "{err}"
    );
    // The image's own seq disagrees with its annotations'.
    sample.rewrite_coco(|c| c["images"][2]["seq"] = 20.into());
    let err = error_of(&sample, &tmp.path().join("out"));
    assert!(
        err.contains("annotations[4].seq") && err.contains("images[2].seq"),
        "{err}"
    );
    // A view with neither a seq nor annotations nor a plant: its sequence is unknown, so
    // it is left out and named in the summary; the rest imports.
    sample.rewrite_coco(|c| {
        let anns: Vec<Value> = c["annotations"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| a["image_id"] != 6)
            .cloned()
            .collect();
        c["annotations"] = Value::Array(anns);
    });
    let out = tmp.path().join("out");
    let summary = import_authors_layout(&sample.dir, &out, &options(), &|_, _| {}).unwrap();
    let name = sample.coco["images"][5]["file_name"].as_str().unwrap();
    assert_eq!(summary.skipped_without_sequence, [name]);
    assert_eq!(summary.views, 5);
    assert_eq!(Dataset::open(&out).unwrap().len(), 5);
    std::fs::remove_dir_all(&out).unwrap();
    // With a seq of its own, the same image is kept.
    sample.rewrite_coco(|c| {
        let anns: Vec<Value> = c["annotations"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| a["image_id"] != 6)
            .cloned()
            .collect();
        c["annotations"] = Value::Array(anns);
        c["images"][5]["seq"] = 20.into();
    });
    let summary = import_authors_layout(&sample.dir, &out, &options(), &|_, _| {}).unwrap();
    assert!(summary.skipped_without_sequence.is_empty());
    assert_eq!(summary.views, 6);
}

#[test]
fn sizes_splits_and_intrinsics_are_checked() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = write_sample(&tmp.path().join("authors"));
    // An image entry whose size is not the camera's.
    sample.rewrite_coco(|c| c["images"][0]["width"] = 20.into());
    let err = error_of(&sample, &tmp.path().join("out"));
    assert!(
        err.contains("images[0].width") && err.contains("20x12"),
        "{err}"
    );
    // Splits on some images only.
    sample.rewrite_coco(|c| c["images"][0]["split"] = "test".into());
    let err = error_of(&sample, &tmp.path().join("out"));
    assert!(err.contains("images[1].split"), "{err}");
    // Without intrinsics.json, a 16 x 12 image is not the L515's.
    sample.rewrite_coco(|_| {});
    std::fs::remove_file(sample.dir.join("intrinsics.json")).unwrap();
    let err = error_of(&sample, &tmp.path().join("out"));
    assert!(
        err.contains("intrinsics.json") && err.contains("L515"),
        "{err}"
    );
}

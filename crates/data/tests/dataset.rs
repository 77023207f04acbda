//! Writer -> loader round trips, and the refusals of broken or half-written folders.

mod common;

use motdetr_data::{
    CocoFile, DataError, Dataset, DatasetWriter, LayoutHint, PcdEncoding, PcdLayout, PcdStorage,
    Split, WriterOptions, read_pcd,
};
use motdetr_geometry::OrganisedCloud;

fn same_depth(a: &[f32], b: &[f32]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        let (xv, yv) = (x.is_finite() && *x > 0.0, y.is_finite() && *y > 0.0);
        assert_eq!(xv, yv, "{x} vs {y}");
        if xv {
            assert!((x - y).abs() <= 0.0005 + 1e-6, "{x} vs {y}");
        }
    }
}

#[test]
fn views_round_trip_through_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    let views = common::all_views(6, 4, 1);
    for (enc, layout) in [
        (PcdEncoding::Binary, PcdLayout::Standard),
        (PcdEncoding::Ascii, PcdLayout::Transposed),
    ] {
        let d = dir.path().join(format!("{enc:?}"));
        let mut opts = WriterOptions::new("test");
        opts.pcd = Some(PcdStorage {
            encoding: enc,
            layout,
        });
        common::write_dataset(&d, &views, opts);
        let ds = Dataset::open(&d).unwrap();
        assert_eq!(ds.len(), views.len());
        assert_eq!(ds.manifest().plants.len(), 3);
        assert_eq!(ds.manifest().splits[&Split::Test], 2 * (12 + 4));
        for v in &views {
            let back = ds.view_by_name(&v.name).unwrap();
            assert_eq!(back.rgb, v.rgb);
            assert_eq!(back.intrinsics, v.intrinsics);
            assert!(
                back.pose.centre_distance(&v.pose) < 1e-12 && back.pose.angle_to(&v.pose) < 1e-9
            );
            assert_eq!(
                (&back.plant, back.split, &back.seq, back.frame, back.capture),
                (&v.plant, v.split, &v.seq, v.frame, v.capture)
            );
            same_depth(
                &back.depth.as_ref().unwrap().metres,
                &v.depth.as_ref().unwrap().metres,
            );
            // The PCD holds the unquantised cloud back-projected from the f32 depth.
            let want = OrganisedCloud::from_depth(&v.depth.as_ref().unwrap().metres, &v.intrinsics)
                .unwrap();
            let got = back.cloud.as_ref().unwrap();
            for (p, q) in got.points().iter().zip(want.points()) {
                for k in 0..3 {
                    assert!(p[k] == q[k] || (p[k].is_nan() && q[k].is_nan()));
                }
            }
            assert_eq!(back.annotations.len(), v.annotations.len());
            for (a, b) in back.annotations.iter().zip(&v.annotations) {
                assert_eq!(
                    (
                        a.track_id,
                        a.bbox,
                        a.visible_fraction,
                        a.center_3d,
                        a.radius
                    ),
                    (
                        b.track_id,
                        b.bbox,
                        b.visible_fraction,
                        b.center_3d,
                        b.radius
                    )
                );
                assert_eq!(a.seq.as_ref().unwrap().to_string(), v.plant);
            }
        }
        // The PCD is readable with auto-detection from the image size, and carries the pose.
        let im = ds.image(0);
        let pcd = read_pcd(
            &d.join(im.pcd_file.as_ref().unwrap()),
            LayoutHint::Auto {
                image_width: 32,
                image_height: 24,
            },
        )
        .unwrap();
        assert_eq!(pcd.layout, layout);
        let v0 = ds.view(0).unwrap();
        assert_eq!(pcd.viewpoint, v0.pose.to_viewpoint());
    }
}

#[test]
fn output_is_independent_of_call_order() {
    let dir = tempfile::tempdir().unwrap();
    let views = common::all_views(3, 2, 2);
    let mut rev = views.clone();
    rev.reverse();
    common::write_dataset(&dir.path().join("a"), &views, WriterOptions::new("x"));
    common::write_dataset(&dir.path().join("b"), &rev, WriterOptions::new("x"));
    for f in [
        "annotations.json",
        "dataset.json",
        "pcd/p1_rand_001.pcd",
        "depth/p0_path0_002.png",
    ] {
        assert_eq!(
            std::fs::read(dir.path().join("a").join(f)).unwrap(),
            std::fs::read(dir.path().join("b").join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn half_written_dataset_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let views = common::all_views(2, 1, 3);
    let w = DatasetWriter::create(dir.path(), WriterOptions::new("x")).unwrap();
    for v in &views[..3] {
        w.add_view(v).unwrap();
    }
    // The writer "dies" here: no finish().
    drop(w);
    let e = Dataset::open(dir.path()).unwrap_err();
    assert!(matches!(e, DataError::Incomplete { .. }));
    let msg = e.to_string();
    assert!(
        msg.contains("dataset.json") && msg.contains("not a complete dataset"),
        "{msg}"
    );
    // A non-empty folder is never written into: a dataset is replaced through a
    // temporary sibling (motdetr_data::replace), so a killed rewrite leaves the earlier one.
    let e = DatasetWriter::create(dir.path(), WriterOptions::new("x"))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("not empty") && e.contains("replace::write_dir"),
        "{e}"
    );
}

/// A dataset rewritten through `replace::write_dir` is the new one whole (a smaller
/// rewrite leaves none of the earlier views' files); a rewrite that fails half-way leaves
/// the earlier dataset as it was.
#[test]
fn a_dataset_is_replaced_whole_or_not_at_all() {
    use motdetr_data::replace::{checked_out, write_dir};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let views = common::all_views(2, 1, 3);
    let write = |views: &[motdetr_data::ViewRecord], fail: bool| {
        let out_c = checked_out(&out, true, None)?;
        write_dir(&out_c, "writing", |tmp| {
            let w = DatasetWriter::create(tmp, WriterOptions::new("x"))?;
            for v in views {
                w.add_view(v)?;
            }
            if fail {
                return Err(DataError::Io {
                    path: tmp.to_path_buf(),
                    source: std::io::Error::other("killed"),
                });
            }
            w.finish().map(|_| ())
        })
    };
    write(&views, false).unwrap();
    let all = Dataset::open(&out).unwrap().len();
    assert_eq!(all, views.len());
    write(&views[..2], true).unwrap_err();
    assert_eq!(Dataset::open(&out).unwrap().len(), all);
    write(&views[..2], false).unwrap();
    assert_eq!(Dataset::open(&out).unwrap().len(), 2);
    let rgb = std::fs::read_dir(out.join("rgb")).unwrap().count();
    assert_eq!(rgb, 2, "no earlier view's file stays");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["ds"], "no temporary folder stays");
}

#[test]
fn bad_views_are_refused_with_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let views = common::all_views(2, 1, 4);
    let w = DatasetWriter::create(dir.path(), WriterOptions::new("x")).unwrap();
    w.add_view(&views[0]).unwrap();
    let e = w.add_view(&views[0]).unwrap_err().to_string();
    assert!(e.contains("duplicate"), "{e}");
    let mut v = views[1].clone();
    v.name = "a/b".into();
    assert!(w.add_view(&v).unwrap_err().to_string().contains("name"));
    let mut v = views[1].clone();
    v.rgb.data.pop();
    assert!(w.add_view(&v).unwrap_err().to_string().contains("rgb"));
    let mut v = views[1].clone();
    v.depth = None;
    assert!(w.add_view(&v).unwrap_err().to_string().contains("depth"));
    let mut v = views[1].clone();
    v.split = Split::Test; // p0 is a train-pool plant
    assert!(w.add_view(&v).unwrap_err().to_string().contains("split"));
    let mut v = views[1].clone();
    v.annotations[0].bbox.w = f64::NAN;
    assert!(
        w.add_view(&v)
            .unwrap_err()
            .to_string()
            .contains("annotations[0].bbox")
    );
    // The file lists the tomato only: another class would name no category.
    let mut v = views[1].clone();
    v.annotations[0].category_id = 2;
    let e = w.add_view(&v).unwrap_err().to_string();
    assert!(e.contains("annotations[0].category_id"), "{e}");
}

#[test]
fn corrupt_and_missing_files_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let views = common::all_views(2, 1, 5);
    common::write_dataset(dir.path(), &views, WriterOptions::new("x"));
    let ds = Dataset::open(dir.path()).unwrap();
    let im = ds.image(0).clone();
    // Truncated PCD.
    let pcd = dir.path().join(im.pcd_file.as_ref().unwrap());
    let bytes = std::fs::read(&pcd).unwrap();
    std::fs::write(&pcd, &bytes[..bytes.len() / 2]).unwrap();
    let e = ds.view(0).unwrap_err().to_string();
    assert!(
        e.contains(&im.pcd_file.clone().unwrap()) && e.contains("DATA"),
        "{e}"
    );
    // Missing depth PNG.
    let im1 = ds.image(1).clone();
    std::fs::remove_file(dir.path().join(im1.depth_file.as_ref().unwrap())).unwrap();
    let e = ds.view(1).unwrap_err().to_string();
    assert!(e.contains(im1.depth_file.as_ref().unwrap()), "{e}");
    // Corrupt RGB PNG.
    let im2 = ds.image(2).clone();
    std::fs::write(dir.path().join(&im2.file_name), b"not a png").unwrap();
    let e = ds.view(2).unwrap_err().to_string();
    assert!(e.contains(&im2.file_name) && e.contains("PNG"), "{e}");
    // Impossible camera.
    let im3 = ds.image(3).clone();
    let cam = dir.path().join(im3.camera_file.as_ref().unwrap());
    let text = std::fs::read_to_string(&cam)
        .unwrap()
        .replace("\"fx\": 30.0", "\"fx\": -30.0");
    std::fs::write(&cam, text).unwrap();
    let e = ds.view(3).unwrap_err().to_string();
    assert!(
        e.contains(im3.camera_file.as_ref().unwrap()) && e.contains("fx"),
        "{e}"
    );
    // Corrupt COCO file and manifest.
    let ann = dir.path().join("annotations.json");
    let mut coco = CocoFile::read(&ann).unwrap();
    coco.annotations[0].image_id = 999;
    std::fs::write(&ann, serde_json::to_vec(&coco).unwrap()).unwrap();
    let e = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("annotations.json") && e.contains("image_id"),
        "{e}"
    );
    std::fs::write(dir.path().join("dataset.json"), b"{\"format\": 1").unwrap();
    let e = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(e.contains("dataset.json"), "{e}");
    // Not a folder at all.
    let e = Dataset::open(dir.path().join("nope"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope"), "{e}");
}

#[test]
fn rgb_falls_back_to_the_pcd_colours() {
    // The authors take the RGB image from the PCD: a dataset without rgb PNGs still loads.
    let dir = tempfile::tempdir().unwrap();
    let views = common::all_views(2, 1, 6);
    common::write_dataset(dir.path(), &views, WriterOptions::new("x"));
    let ds = Dataset::open(dir.path()).unwrap();
    std::fs::remove_file(dir.path().join(&ds.image(0).file_name)).unwrap();
    let v = ds.view(0).unwrap();
    assert_eq!(v.rgb, views.iter().find(|x| x.name == v.name).unwrap().rgb);
}

/// `dataset.json` records the world frame and limits; a manifest written before the field
/// existed reads as "none recorded"; impossible limits are refused naming the field.
#[test]
fn the_world_frame_is_recorded_and_older_manifests_read_without_it() {
    let dir = tempfile::tempdir().unwrap();
    let views = common::all_views(2, 1, 5);
    let mut o = WriterOptions::new("x");
    o.world_frame = Some(motdetr_data::WorldFrame::REAL_ROBOT_BASE);
    common::write_dataset(dir.path(), &views, o);
    let ds = Dataset::open(dir.path()).unwrap();
    assert_eq!(
        ds.world_frame(),
        Some(&motdetr_data::WorldFrame::REAL_ROBOT_BASE)
    );
    let path = dir.path().join(motdetr_data::MANIFEST_FILE);
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(m["world_frame"]["frame"], "robot_base", "{m}");
    assert_eq!(m["world_frame"]["limits"]["abs_y"], true, "{m}");
    // An older manifest: no field.
    let mut old = m.clone();
    old.as_object_mut().unwrap().remove("world_frame");
    std::fs::write(&path, old.to_string()).unwrap();
    assert_eq!(Dataset::open(dir.path()).unwrap().world_frame(), None);
    // Limits with min >= max.
    m["world_frame"]["limits"]["z"] = serde_json::json!([1.5, 0.2]);
    std::fs::write(&path, m.to_string()).unwrap();
    let err = Dataset::open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("dataset.json") && err.contains("world_frame.limits"),
        "{err}"
    );
}

//! Dataset generation: same seed -> identical bytes, the data crate reads it back, bad
//! input is refused before anything looks complete.

use std::collections::BTreeMap;
use std::path::Path;

use motdetr_data::{Dataset, MANIFEST_FILE, SeqId};
use motdetr_geometry::Intrinsics;
use motdetr_synth::DropRule;
use motdetr_synth::dataset::{CameraMode, GenerateConfig, generate};

fn small(plants: usize, views: usize, seed: u64) -> GenerateConfig {
    let mut cfg = GenerateConfig::new(plants, views, seed);
    cfg.intrinsics = Intrinsics::realsense_l515_960x540()
        .scaled(0.125, 0.125)
        .unwrap();
    cfg.drop_rule = DropRule::for_image(cfg.intrinsics.width(), cfg.intrinsics.height());
    cfg.background_plants = 1;
    cfg
}

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn same_seed_gives_identical_bytes() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = small(2, 3, 42);
    generate(a.path(), &cfg, &|_, _| {}).unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    two.install(|| generate(b.path(), &cfg, &|_, _| {}))
        .unwrap();
    let (fa, fb) = (files(a.path()), files(b.path()));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(v == &fb[k], "{k} differs");
    }
    assert!(fa.keys().any(|k| k.starts_with("pcd/")) && fa.keys().any(|k| k.starts_with("depth/")));
    // A different seed gives a different dataset.
    let c = tempfile::tempdir().unwrap();
    generate(c.path(), &small(2, 3, 43), &|_, _| {}).unwrap();
    assert_ne!(
        files(c.path())["rgb/plant_000_00000.png"],
        fa["rgb/plant_000_00000.png"]
    );
}

#[test]
fn the_data_crate_reads_it_back() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = small(2, 4, 7);
    cfg.camera = CameraMode::Robot;
    cfg.pcd = false;
    let s = generate(dir.path(), &cfg, &|_, _| {}).unwrap();
    assert_eq!(s.views, 8);
    let ds = Dataset::open(dir.path()).unwrap();
    assert_eq!(ds.len(), 8);
    let mut test_views = 0;
    for i in 0..ds.len() {
        let img = ds.image(i);
        let plant = img.plant.clone().unwrap();
        assert!(img.seq.as_ref().unwrap().to_string().starts_with(&plant));
        if ds.split(i) == motdetr_data::Split::Test {
            test_views += 1;
        }
        for a in ds.annotations(i) {
            assert_eq!(a.seq, SeqId::Str(plant.clone()));
            assert!(a.track_id >= 1);
            assert!(a.visible_fraction.unwrap() >= 0.1);
            assert!(a.radius.unwrap() > 0.0);
        }
        let v = ds.view(i).unwrap();
        assert_eq!(v.rgb.width, cfg.intrinsics.width());
    }
    assert_eq!(test_views, 4, "one of two plants is a test plant");
}

#[test]
fn bad_input_is_refused_and_nothing_looks_complete() {
    let dir = tempfile::tempdir().unwrap();
    let err = generate(&dir.path().join("a"), &small(0, 3, 1), &|_, _| {}).unwrap_err();
    assert!(err.to_string().contains("plants"), "{err}");
    let err = generate(&dir.path().join("b"), &small(1, 0, 1), &|_, _| {}).unwrap_err();
    assert!(err.to_string().contains("views"), "{err}");
    // The output path is a file: cannot create the folder.
    let file = dir.path().join("file");
    std::fs::write(&file, b"x").unwrap();
    assert!(generate(&file.join("out"), &small(1, 1, 1), &|_, _| {}).is_err());
    // A non-empty folder without overwrite is refused and left alone.
    let busy = dir.path().join("busy");
    std::fs::create_dir(&busy).unwrap();
    std::fs::write(busy.join("keep.txt"), b"mine").unwrap();
    assert!(generate(&busy, &small(1, 1, 1), &|_, _| {}).is_err());
    assert_eq!(std::fs::read(busy.join("keep.txt")).unwrap(), b"mine");
    assert!(!busy.join(MANIFEST_FILE).exists());
    // An impossible camera cannot even be made.
    assert!(Intrinsics::new(600.0, 600.0, 0.0, 0.0, 0, 10).is_err());
    // Robot grids: a NaN or reversed extent, or no plane distance, names the field.
    let robot = |edit: &dyn Fn(&mut GenerateConfig)| {
        let mut cfg = small(1, 2, 1);
        cfg.camera = CameraMode::Robot;
        edit(&mut cfg);
        generate(&dir.path().join("robot"), &cfg, &|_, _| {}).unwrap_err()
    };
    for err in [
        robot(&|c| c.robot_path.lateral = [f64::NAN, 0.1]),
        robot(&|c| c.robot_path.height = [1.0, 0.5]),
        robot(&|c| c.robot_path.distances.clear()),
        robot(&|c| c.robot_path.distances = vec![0.4, -0.6]),
    ] {
        assert!(err.to_string().contains("robot_path"), "{err}");
    }
    assert!(!dir.path().join("robot").join(MANIFEST_FILE).exists());
}

#[test]
fn view_counts_past_the_bound_are_refused_before_anything_is_written() {
    use motdetr_synth::dataset::MAX_VIEWS;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // One plant with too many views, a product past the bound, and one that wraps a usize:
    // each is refused naming the field, before the folder (or a viewpoint) exists.
    for (cfg, field) in [
        (small(1, MAX_VIEWS + 1, 1), "`views`"),
        (small(MAX_VIEWS / 1000 + 1, 1000, 1), "`plants x views`"),
        (small(usize::MAX / 2, 3, 1), "`plants x views`"),
    ] {
        assert!(cfg.validate().is_err());
        let err = generate(&out, &cfg, &|_, _| {}).unwrap_err().to_string();
        assert!(
            err.contains(field) && err.contains(&MAX_VIEWS.to_string()),
            "{err}"
        );
        assert!(!out.exists(), "{err}");
    }
    // The bound itself is a valid count.
    assert_eq!(
        small(MAX_VIEWS / 1000, 1000, 1).total_views().unwrap(),
        MAX_VIEWS
    );
    // Background plants that cannot be placed are refused, not silently fewer.
    let mut crowded = small(2, 1, 1);
    crowded.background_plants = motdetr_synth::scene::MAX_BACKGROUND_PLANTS + 1;
    let err = generate(&out, &crowded, &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`background_plants`") && err.contains("20"),
        "{err}"
    );
    assert!(!out.exists(), "{err}");
}

/// `overwrite` replaces an earlier dataset whole and only once the new one is complete: a
/// regeneration killed half-way leaves the earlier dataset readable, a smaller rerun leaves
/// none of the earlier views' files, and a folder that is not a dataset is refused even
/// with `overwrite`.
#[test]
fn overwrite_replaces_an_earlier_dataset_whole_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    generate(&out, &small(2, 3, 1), &|_, _| {}).unwrap();
    let mut again = small(1, 2, 2);
    assert!(
        generate(&out, &again, &|_, _| {}).is_err(),
        "needs overwrite"
    );
    again.overwrite = true;
    // Killed while writing (a panic in the progress callback): the earlier set stays.
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        generate(&out, &again, &|done, _| assert!(done < 2, "killed"))
    }));
    assert!(killed.is_err());
    assert_eq!(Dataset::open(&out).unwrap().len(), 6);
    // The rerun replaces it (and the killed run's temporary folder goes).
    let s = generate(&out, &again, &|_, _| {}).unwrap();
    assert_eq!((s.views, Dataset::open(&out).unwrap().len()), (2, 2));
    let fresh = dir.path().join("fresh");
    generate(&fresh, &small(1, 2, 2), &|_, _| {}).unwrap();
    assert_eq!(
        files(&out),
        files(&fresh),
        "nothing of the earlier set stays"
    );
    let mut left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["ds", "fresh"]);
    // A user's folder is not a dataset: refused with overwrite too, left as it was.
    let user = dir.path().join("user");
    std::fs::create_dir(&user).unwrap();
    std::fs::write(user.join("keep.txt"), b"mine").unwrap();
    let e = generate(&user, &again, &|_, _| {}).unwrap_err().to_string();
    assert!(e.contains("not a dataset"), "{e}");
    assert_eq!(std::fs::read(user.join("keep.txt")).unwrap(), b"mine");
    assert_eq!(std::fs::read_dir(&user).unwrap().count(), 1);
}

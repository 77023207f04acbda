//! A run's data from generated datasets (`motdetr_model::run_folder`): train and val splits,
//! each dataset's normalisation against explicit and recorded limits, the query count, and
//! a resumed run's data from its `run.json`.

use motdetr_geometry::{Intrinsics, WorkspaceLimits};
use motdetr_model::MotDetrConfig;
use motdetr_model::fit::{FitConfig, RUN_FILE};
use motdetr_model::input::{AugmentConfig, InputNormalisation};
use motdetr_model::run_folder::{
    DataRequest, DatasetSource, Limits, RunData, RunFolderError, RunNote, load_resumed,
};
use motdetr_model::train::TrainConfig;
use motdetr_synth::DropRule;
use motdetr_synth::dataset::{GenerateConfig, generate};
use std::path::{Path, PathBuf};

/// Two plants of 96 x 64 views (random cameras, the synthetic plant frame recorded), a
/// quarter of each plant's views for validation; `test_plants` of them for test only.
fn dataset(dir: &Path, test_plants: usize) -> PathBuf {
    let out = dir.join(format!("data{test_plants}"));
    let mut cfg = GenerateConfig::new(2, 4, 11);
    cfg.intrinsics = Intrinsics::realsense_l515_960x540()
        .scaled(96.0 / 960.0, 64.0 / 540.0)
        .unwrap();
    cfg.drop_rule = DropRule::for_image(96, 64);
    cfg.background_plants = 0;
    cfg.test_plants = test_plants;
    cfg.val_fraction = 0.25;
    cfg.pcd = false;
    generate(&out, &cfg, &|_, _| {}).unwrap();
    out
}

fn request(path: &Path) -> DataRequest {
    DataRequest {
        datasets: vec![DatasetSource {
            path: path.to_path_buf(),
            repeat: 2,
        }],
        need_xyz: true,
        limits: Limits {
            fallback: InputNormalisation::default(),
            explicit: false,
            recorded: None,
        },
        augment: AugmentConfig::new(),
        val_views: None,
        validate_on_train: false,
        id_within_sequence: true,
    }
}

#[test]
fn a_runs_data_its_checks_and_its_resumption() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(tmp.path(), 0);
    let data = RunData::load(&request(&data)).unwrap();
    let train = data.set.sources[0].views.len();
    assert!(
        train >= 4 && !data.val.is_empty(),
        "{train} / {}",
        data.val.len()
    );
    assert_eq!(train + data.val.len(), 8, "every view is train or val");
    assert_eq!(data.sources[0].repeat, 2);
    assert_eq!(data.sources[0].views, train);
    assert_eq!(
        data.sources[0].normalisation.map(|n| n.limits),
        Some(WorkspaceLimits::SYNTHETIC_PLANT),
        "the dataset's own frame"
    );
    assert!(data.notes.is_empty(), "{:?}", data.notes);
    assert!(data.set.id_groups.is_some());
    assert!(!data.identities.is_empty());

    let path = tmp.path().join("data0");
    // At most one validation view; the training views themselves with validate_on_train.
    let mut r = request(&path);
    r.val_views = Some(1);
    assert_eq!(RunData::load(&r).unwrap().val.len(), 1);
    r.validate_on_train = true;
    r.val_views = None;
    assert_eq!(RunData::load(&r).unwrap().val.len(), train);

    // Explicit limits: the same as the dataset's are fine, others are refused.
    let mut r = request(&path);
    r.limits.explicit = true;
    RunData::load(&r).unwrap();
    r.limits.fallback = InputNormalisation {
        limits: WorkspaceLimits::REAL_ROBOT,
    };
    let e = RunData::load(&r).err().unwrap();
    assert!(matches!(e, RunFolderError::OwnFrame { .. }), "{e}");
    // A resumed run whose dataset now records other limits than it was trained with.
    let mut r = request(&path);
    let mut recorded = data.sources.clone();
    recorded[0].normalisation = Some(InputNormalisation {
        limits: WorkspaceLimits::REAL_ROBOT,
    });
    r.limits.recorded = Some(recorded);
    let e = RunData::load(&r).err().unwrap();
    assert!(
        e.to_string()
            .contains("resume on the data the run started with"),
        "{e}"
    );

    // Nothing to train on.
    let mut r = request(&path);
    r.datasets.clear();
    assert!(matches!(RunData::load(&r), Err(RunFolderError::NoData)));
    let mut r = request(&path);
    r.datasets[0].repeat = 0;
    assert!(matches!(
        RunData::load(&r),
        Err(RunFolderError::Count {
            field: "repeat",
            ..
        })
    ));
    let test_only = dataset(tmp.path(), 2);
    let e = RunData::load(&request(&test_only)).err().unwrap();
    assert!(matches!(e, RunFolderError::NoTrainViews { .. }), "{e}");
    let mut r = request(&path);
    r.datasets[0].path = tmp.path().join("missing");
    assert!(matches!(
        RunData::load(&r),
        Err(RunFolderError::Dataset { .. })
    ));

    // Queries: an explicit count below the most tomatoes in a view is refused, a preset's
    // only noted.
    let mut d = RunData::load(&request(&path)).unwrap();
    d.check_queries(100, true).unwrap();
    let e = d.check_queries(0, true).unwrap_err();
    let flag = |_: &'static str| "--queries".to_string();
    assert!(
        e.render(&flag).starts_with("--queries 0 must be at least"),
        "{e}"
    );
    d.check_queries(0, false).unwrap();
    assert!(matches!(
        d.notes[..],
        [RunNote::TooManyObjects { queries: 0, .. }]
    ));
    let said = d.notes[0].render(&|f| format!("<{f}>"));
    assert!(
        said.contains("<model.num_queries>") && said.contains("0 queries"),
        "{said}"
    );

    // A run folder's run.json gives back the same data.
    let model = MotDetrConfig::preset("tiny-3d").unwrap();
    let spec = data.spec(
        "tiny-3d",
        model.into(),
        TrainConfig::new(),
        FitConfig::new(),
        InputNormalisation::default(),
        false,
    );
    assert_eq!(spec.model.num_ids(), data.identities.len());
    assert_eq!(spec.validation_views, data.val.len());
    let run = tmp.path().join("run");
    std::fs::create_dir(&run).unwrap();
    std::fs::write(run.join(RUN_FILE), serde_json::to_vec(&spec).unwrap()).unwrap();
    let (back, resumed) = load_resumed(&run).unwrap();
    assert_eq!(back.sources, spec.sources);
    assert_eq!(resumed.sources, data.sources);
    assert_eq!(resumed.val.len(), data.val.len());
    assert_eq!(resumed.identities.len(), data.identities.len());
    let e = load_resumed(&tmp.path().join("none")).err().unwrap();
    assert!(e.to_string().starts_with("resuming "), "{e}");
}

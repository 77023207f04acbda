//! The engine in-process, on small generated datasets: the oracle detector scores HOTA 1,
//! the report is written in TrackEval's layout, the online pipeline gives the batch
//! evaluation's tracker rows, the per-view rules act as documented, and bad input gives
//! errors that name what is wrong.

mod common;

use motdetr_data::{Dataset, Experiment};
use motdetr_eval::{
    EvalError, EvalObserver, ExperimentChoice, Input, Options, Pipeline, Positions, Preparation,
    Quiet, ViewDetection, ViewDetections, detector_fn, evaluate, oracle_detections,
    prepare_detections, replay, write_report,
};
use motdetr_geometry::DepthBoxRefine;
use motdetr_synth::dataset::CameraMode;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The generated datasets, shared by the tests of this binary (read only).
fn data(camera: CameraMode) -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    static ROBOT: OnceLock<PathBuf> = OnceLock::new();
    static RANDOM: OnceLock<PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(|| tempfile::tempdir().unwrap()).path();
    match camera {
        CameraMode::Robot => ROBOT.get_or_init(|| common::dataset(dir, "robot", camera, 16)),
        _ => RANDOM.get_or_init(|| common::dataset(dir, "random", camera, 16)),
    }
}

/// Counts the callbacks.
#[derive(Default)]
struct Counter {
    announced: usize,
    repetitions: usize,
    sequences: usize,
    warnings: Vec<String>,
    finished: bool,
}

impl EvalObserver for Counter {
    fn started(&mut self, sequences: usize) {
        self.announced = sequences;
    }
    fn repetition(&mut self, _: Experiment, _: usize, _: Option<f64>) {
        self.repetitions += 1;
    }
    fn sequence_done(&mut self, _: &str) {
        self.sequences += 1;
    }
    fn warning(&mut self, message: &str) {
        self.warnings.push(message.to_string());
    }
    fn finished(&mut self) {
        self.finished = true;
    }
}

fn options(data: &Path, experiment: ExperimentChoice, sets: Vec<ViewDetections>) -> Options {
    let mut o = Options::new(data, sets);
    o.experiment = experiment;
    o.reps = 2;
    o.len = 6;
    o.seed = 11;
    o
}

/// The oracle plus, in every view, a low-scoring false positive in the top-left corner
/// with an embedding and a position of its own.
fn oracle_with_junk(dataset: &Dataset) -> ViewDetections {
    let mut set = oracle_detections(dataset, "oracle", Input::ThreeD).unwrap();
    for (k, dets) in set.views.values_mut().enumerate() {
        let dim = dets.first().map_or(0, |d| d.embedding.len());
        if dim == 0 {
            continue;
        }
        let mut embedding = vec![0.0f32; dim];
        embedding[k % dim] = 0.5;
        dets.push(ViewDetection {
            bbox: [1.0, 1.0, 6.0, 6.0],
            score: 0.2,
            embedding,
            position: Some([5.0, 5.0, 5.0 + k as f64]),
        });
    }
    set
}

#[test]
fn the_oracle_scores_hota_one_and_the_report_is_written_as_trackeval_folders() {
    let data = data(CameraMode::Robot);
    let dataset = Dataset::open(data).unwrap();
    let oracle = oracle_detections(&dataset, "oracle", Input::ThreeD).unwrap();
    let mut o = options(data, ExperimentChoice::All, vec![oracle]);
    o.pose_noise = vec![0.01];
    let mut counter = Counter::default();
    let report = evaluate(&o, &mut counter).unwrap();

    // Robot views serve Real-Sort and Real-Random; Synthetic-Random is skipped, said once.
    assert_eq!(report.skipped, [Experiment::SyntheticRandom]);
    assert_eq!(counter.warnings.len(), 1);
    assert!(
        counter.warnings[0].contains("synthetic-random"),
        "{:?}",
        counter.warnings
    );
    let sequences: usize = report
        .drawn
        .iter()
        .flat_map(|d| d.repetitions.iter().map(|r| r.sequences.len()))
        .sum();
    assert_eq!(
        counter.announced,
        2 * sequences,
        "clean and one noise level"
    );
    assert_eq!(counter.sequences, counter.announced);
    assert_eq!(counter.repetitions, 2 * 2 * 2);
    assert!(counter.finished);

    let names: Vec<&str> = report.methods.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "MOT-DETR-3D (oracle)",
            "Hybrid (oracle)",
            "SORT (oracle)",
            "3D position (oracle)"
        ]
    );
    for (experiment, method, hota) in report.mean_hota() {
        if method.starts_with("MOT-DETR") {
            assert!(hota > 99.999, "{experiment} {method}: {hota}");
        }
    }
    let first = &report.clean[0].reps[0].methods[0];
    assert!(first.map.mean_error_m < 1e-9, "{:?}", first.map);
    assert_eq!(
        first.tracks.len(),
        report.drawn[0].repetitions[0].sequences.len()
    );
    assert!(report.detections[0].views.len() == dataset.len());
    assert!(!report.network_rerun);

    let out = tempfile::tempdir().unwrap();
    let files = write_report(&report, out.path()).unwrap();
    let written: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        written,
        [
            "table.md",
            "table.csv",
            "hota_alpha.json",
            "pose_noise.md",
            "pose_noise.csv",
            "eval.json"
        ]
    );
    // Each method's rows, per sequence, in TrackEval's layout; metrics.json as measured.
    let rep = &report.drawn[0].repetitions[0];
    let bench = out.path().join(rep.bench_name(report.clean[0].experiment));
    for m in &report.clean[0].reps[0].methods {
        for t in &m.tracks {
            let file = bench
                .join("trackers")
                .join(&m.slug)
                .join("data")
                .join(format!("{}.txt", t.sequence));
            let text = std::fs::read_to_string(&file).unwrap();
            assert_eq!(
                text,
                motdetr_track::to_mot_text(&t.rows),
                "{}",
                file.display()
            );
        }
    }
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(bench.join("metrics.json")).unwrap())
            .unwrap();
    assert_eq!(metrics["methods"][0]["method"], "MOT-DETR-3D (oracle)");
    assert!(metrics["methods"][0].get("tracks").is_none());
    assert!(bench.join("gt").is_dir() && bench.join("sequences.json").is_file());
    assert!(
        out.path()
            .join("pose-noise-0.01")
            .join(rep.bench_name(report.clean[0].experiment))
            .join("metrics.json")
            .is_file()
    );
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("eval.json")).unwrap())
            .unwrap();
    assert_eq!(eval["options"]["reps"], 2);
    assert_eq!(eval["options"]["positions"], "file");
    assert!(eval["options"].get("detections").is_none());
    assert_eq!(
        eval["experiments"],
        serde_json::json!(["real-sort", "real-random"])
    );
}

/// A report written into an earlier output removes what the earlier one wrote and this one
/// does not (the noise tables and levels, a repetition, an experiment, a row's and a
/// sequence's files), and nothing that is not provably of the layout (a tracker folder the
/// earlier `eval.json` does not list is a user's); into a folder that is not an earlier
/// output it removes nothing.
#[test]
fn a_report_over_an_earlier_one_removes_the_earlier_ones_stale_outputs() {
    let data = data(CameraMode::Robot);
    let dataset = Dataset::open(data).unwrap();
    let oracle = oracle_detections(&dataset, "oracle", Input::ThreeD).unwrap();
    let mut o = options(data, ExperimentChoice::All, vec![oracle]);
    o.pose_noise = vec![0.01];
    let report = evaluate(&o, &mut Quiet).unwrap();
    assert_eq!(report.clean.len(), 2, "Real-Sort and Real-Random");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    write_report(&report, &out).unwrap();

    let experiment = report.clean[0].experiment;
    let reps = &report.drawn[0].repetitions;
    let (kept, dropped) = (
        out.join(reps[0].bench_name(experiment)),
        out.join(reps[1].bench_name(experiment)),
    );
    let slug = &report.clean[0].reps[0].methods[0].slug;
    // A row the earlier eval.json lists (here added to it), and one it does not (a user's).
    let eval_json = out.join("eval.json");
    let mut earlier: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&eval_json).unwrap()).unwrap();
    let mut old = earlier["methods"][0].clone();
    old["slug"] = "old-row".into();
    earlier["methods"].as_array_mut().unwrap().push(old);
    std::fs::write(&eval_json, earlier.to_string()).unwrap();
    for row in ["old-row", "users-row"] {
        let data = kept.join("trackers").join(row).join("data");
        std::fs::create_dir_all(&data).unwrap();
        std::fs::write(data.join("s.txt"), "").unwrap();
    }
    std::fs::create_dir_all(kept.join("gt/old-seq")).unwrap();
    let old_seq = kept.join("trackers").join(slug).join("data/old-seq.txt");
    std::fs::write(&old_seq, "").unwrap();
    let other_level = out.join("pose-noise-0.5");
    std::fs::create_dir_all(&other_level).unwrap();
    std::fs::write(other_level.join("real-sort.json"), "{}").unwrap();
    // Not provably the program's: a user's file, a bench-named folder without
    // sequences.json, a level-named folder without an experiment's draw.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    std::fs::create_dir_all(out.join("real-sort-r9")).unwrap();
    std::fs::create_dir_all(out.join("pose-noise-0.7")).unwrap();

    // The same run with one experiment, one repetition and no pose noise.
    let mut second = report.clone();
    second.noisy.clear();
    second.drawn.truncate(1);
    second.clean.truncate(1);
    second.drawn[0].repetitions.truncate(1);
    second.clean[0].reps.truncate(1);
    let other = report.clean[1].experiment.as_str();
    let mut want: Vec<PathBuf> = vec![
        dropped.clone(),
        kept.join("gt/old-seq"),
        kept.join("trackers/old-row"),
        old_seq.clone(),
        out.join(format!("{other}.json")),
        out.join("pose-noise-0.01"),
        other_level.clone(),
        out.join("pose_noise.csv"),
        out.join("pose_noise.md"),
    ];
    want.extend(
        report.drawn[1]
            .repetitions
            .iter()
            .map(|r| out.join(r.bench_name(report.clean[1].experiment))),
    );
    want.sort();
    assert_eq!(
        motdetr_eval::report::stale_outputs(&second, &out).unwrap(),
        want
    );
    write_report(&second, &out).unwrap();
    for path in &want {
        assert!(!path.exists(), "{} is stale", path.display());
    }
    assert_eq!(std::fs::read(out.join("notes.txt")).unwrap(), b"mine");
    assert!(out.join("real-sort-r9").is_dir() && out.join("pose-noise-0.7").is_dir());
    assert!(kept.join("trackers/users-row/data/s.txt").is_file());
    assert!(kept.join("metrics.json").is_file() && out.join("eval.json").is_file());
    let t = &second.clean[0].reps[0].methods[0].tracks[0];
    assert!(
        kept.join("trackers")
            .join(slug)
            .join(format!("data/{}.txt", t.sequence))
            .is_file()
    );

    // A folder without an earlier eval.json: nothing is removed.
    let user = tmp.path().join("user");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("pose_noise.md"), "mine").unwrap();
    assert!(
        motdetr_eval::report::stale_outputs(&second, &user)
            .unwrap()
            .is_empty()
    );
    write_report(&second, &user).unwrap();
    assert_eq!(std::fs::read(user.join("pose_noise.md")).unwrap(), b"mine");
}

/// A FairMOT detections set (the oracle's boxes and one-hot embeddings, 2D, recorded as
/// FairMOT's) gets a `FairMOT (<label>)` row tracked by the JDE tracker, beside the
/// MOT-DETR rows, in the clean table (Table 3) and the pose-noise table (Table 6), with
/// letter groups; the written file records its network.
#[test]
fn a_fairmot_detections_set_gets_a_fairmot_row_tracked_by_jde() {
    let data = data(CameraMode::Robot);
    let dataset = Dataset::open(data).unwrap();
    let mut fairmot = oracle_detections(&dataset, "fm", Input::TwoD).unwrap();
    fairmot.network = motdetr_eval::Network::FairMot;
    let file = tempfile::tempdir().unwrap();
    let path = file.path().join("fm.json");
    fairmot.write(&path).unwrap();
    assert!(
        std::fs::read_to_string(&path)
            .unwrap()
            .contains("\"network\":\"fairmot\"")
    );
    let fairmot = ViewDetections::read(&path).unwrap();
    assert_eq!(fairmot.network, motdetr_eval::Network::FairMot);
    let motdetr = oracle_detections(&dataset, "oracle", Input::ThreeD).unwrap();
    let mut o = options(data, ExperimentChoice::All, vec![motdetr, fairmot]);
    o.reps = 3;
    o.pose_noise = vec![0.01];
    let report = evaluate(&o, &mut Quiet).unwrap();
    let rows: Vec<(&str, motdetr_track::TrackerKind)> = report
        .methods
        .iter()
        .map(|m| (m.name.as_str(), m.tracker))
        .collect();
    assert_eq!(rows[1], ("FairMOT (fm)", motdetr_track::TrackerKind::Jde));
    assert_eq!(rows[0].0, "MOT-DETR-3D (oracle)");
    for (experiment, method, hota) in report.mean_hota() {
        assert!(
            hota.is_finite() && hota > 0.0,
            "{experiment} {method}: {hota}"
        );
    }
    let out = tempfile::tempdir().unwrap();
    write_report(&report, out.path()).unwrap();
    let row = |table: &str| {
        let text = std::fs::read_to_string(out.path().join(table)).unwrap();
        let lines: Vec<String> = text
            .lines()
            .filter(|l| l.contains("FairMOT (fm)"))
            .map(str::to_string)
            .collect();
        assert_eq!(lines.len(), 2, "{table}: one row per experiment: {text}");
        lines
    };
    // Table 3: every metric with its letter group, `(a)`, `(ab)`, ...
    for line in row("table.md") {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        for cell in &cells[3..cells.len() - 1] {
            let group = cell.rsplit_once(" (").map(|(_, g)| g.trim_end_matches(')'));
            assert!(
                group.is_some_and(|g| !g.is_empty() && g.chars().all(|c| c.is_ascii_lowercase())),
                "{cell} in {line}"
            );
        }
    }
    // Table 6: the row at the noise level.
    assert!(row("pose_noise.md").iter().all(|l| l.contains("| 0.01 |")));
    row("table.csv");
}

/// The online pipeline, fed the same detections view by view with the same rules (score
/// floor, depth boxes, median positions, centre shift), gives every row the batch
/// evaluation's tracker rows, frame for frame.
#[test]
fn the_pipeline_gives_the_batch_evaluations_rows() {
    let data = data(CameraMode::Random);
    let dataset = Dataset::open(data).unwrap();
    let set = oracle_with_junk(&dataset);
    let mut o = options(data, ExperimentChoice::SyntheticRandom, vec![set.clone()]);
    o.min_score = 0.5;
    o.positions = Positions::Median;
    o.centre_shift = 1.0;
    o.box_refine = Some(DepthBoxRefine::default());
    let report = evaluate(&o, &mut Quiet).unwrap();
    let mut compared = 0;
    for (rep, result) in report.drawn[0]
        .repetitions
        .iter()
        .zip(&report.clean[0].reps)
    {
        for (s, seq) in rep.sequences.iter().enumerate() {
            for (method, measured) in report.methods.iter().zip(&result.methods) {
                let mut pipeline = Pipeline::replaying(set.clone(), method, &o).unwrap();
                let mut rows = Vec::new();
                for &v in &seq.views {
                    let frame = pipeline.process(&dataset.view(v).unwrap()).unwrap();
                    assert!(frame.detections.iter().all(|d| d.score >= 0.5));
                    rows.extend(frame.rows);
                }
                assert_eq!(pipeline.frames() as usize, seq.views.len());
                assert!(!rows.is_empty());
                assert_eq!(
                    rows, measured.tracks[s].rows,
                    "{} on {}",
                    method.name, seq.name
                );
                if method.name.starts_with("MOT-DETR") {
                    assert!(!pipeline.map().objects.is_empty());
                }
                compared += 1;
            }
        }
    }
    assert_eq!(
        compared,
        2 * 4 * report.drawn[0].repetitions[0].sequences.len()
    );
    // `replay`: the same for the first sequence in one call, with the row's final map.
    for (m, measured) in report.clean[0].reps[0].methods.iter().enumerate() {
        let replayed = replay(&report, &o, m).unwrap();
        assert_eq!(
            replayed.views,
            report.drawn[0].repetitions[0].sequences[0].views
        );
        assert_eq!(replayed.rows, measured.tracks[0].rows);
    }
    let e = replay(&report, &o, report.methods.len()).unwrap_err();
    assert!(e.to_string().contains("4 rows"), "{e}");
}

#[test]
fn preparation_drops_low_scores_refines_3d_boxes_only_and_recomputes_positions() {
    let data = data(CameraMode::Robot);
    let dataset = Dataset::open(data).unwrap();
    let mut three = oracle_with_junk(&dataset);
    let mut two = three.clone();
    two.model = "two".into();
    two.input = Input::TwoD;
    // Boxes grown by 40 %: the refinement has something to do.
    let grow = |s: &mut ViewDetections| {
        for d in s.views.values_mut().flatten() {
            let [x, y, w, h] = d.bbox;
            d.bbox = [x - 0.2 * w, y - 0.2 * h, 1.4 * w, 1.4 * h];
        }
    };
    grow(&mut three);
    grow(&mut two);
    let mut o = options(data, ExperimentChoice::RealSort, Vec::new());
    o.min_score = 0.5;
    o.positions = Positions::Median;
    o.box_refine = Some(DepthBoxRefine::default());
    let out = prepare_detections(&o, &dataset, &[three.clone(), two.clone()]).unwrap();
    assert_eq!(out[0].source, three.source);
    let (mut refined, mut kept, mut moved) = (0, 0, 0);
    for (view, dets) in &out[0].views {
        let before: Vec<&ViewDetection> = three.views[view]
            .iter()
            .filter(|d| d.score >= 0.5)
            .collect();
        assert_eq!(dets.len(), before.len(), "{view}: the junk is dropped");
        for (after, before) in dets.iter().zip(before) {
            refined += usize::from(after.bbox != before.bbox);
            moved += usize::from(after.position != before.position);
        }
        for (a, b) in out[1].views[view].iter().zip(&two.views[view]) {
            kept += usize::from(a.bbox == b.bbox);
        }
    }
    assert!(
        refined > 10 && moved > 10,
        "{refined} boxes, {moved} positions"
    );
    let boxes_2d: usize = out[1].views.values().map(Vec::len).sum();
    assert_eq!(kept, boxes_2d, "a 2D set keeps its boxes");

    // The files' positions with new boxes are refused, naming both fields.
    o.positions = Positions::File;
    match prepare_detections(&o, &dataset, &[three]).unwrap_err() {
        EvalError::Conflict { field, other, .. } => {
            assert_eq!((field, other), ("box_refine", "positions"))
        }
        e => panic!("{e}"),
    }
}

#[test]
fn bad_input_gives_errors_that_name_the_set_the_view_or_the_field() {
    let data = data(CameraMode::Robot);
    let dataset = Dataset::open(data).unwrap();
    let oracle = oracle_detections(&dataset, "oracle", Input::ThreeD).unwrap();

    let mut missing = oracle.clone();
    missing.views.clear();
    let e = evaluate(
        &options(data, ExperimentChoice::RealSort, vec![missing]),
        &mut Quiet,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("model `oracle`") && e.contains("lacks"), "{e}");

    let e = evaluate(
        &options(
            data,
            ExperimentChoice::SyntheticRandom,
            vec![oracle.clone()],
        ),
        &mut Quiet,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("synthetic-random"), "{e}");

    let e = evaluate(
        &options(data, ExperimentChoice::RealSort, Vec::new()),
        &mut Quiet,
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::Option {
                field: "detections",
                ..
            }
        ),
        "{e}"
    );

    let twice = vec![oracle.clone(), oracle.clone()];
    let e = evaluate(
        &options(data, ExperimentChoice::RealSort, twice),
        &mut Quiet,
    )
    .unwrap_err();
    assert!(e.to_string().contains("label `oracle`"), "{e}");

    let mut o = options(data, ExperimentChoice::RealSort, vec![oracle.clone()]);
    o.tracker.cosine_gate = 0.0;
    let e = evaluate(&o, &mut Quiet).unwrap_err();
    assert!(
        matches!(
            e,
            EvalError::Option {
                field: "tracker.cosine_gate",
                ..
            }
        ),
        "{e}"
    );

    let o = options(
        &data.join("no-such-dataset"),
        ExperimentChoice::RealSort,
        vec![oracle.clone()],
    );
    let e = evaluate(&o, &mut Quiet).unwrap_err().to_string();
    assert!(e.contains("no-such-dataset"), "{e}");

    // The pipeline names the frame and view of a detector's failure and stays at its frame.
    let mut pipeline = Pipeline::new(
        Box::new(detector_fn(Input::ThreeD, |view| {
            Err(EvalError::Detector {
                at: String::new(),
                message: format!("camera unplugged before {}", view.name),
            })
        })),
        Box::new(motdetr_track::MotDetrTracker::new(Default::default()).unwrap()),
    );
    let view = dataset.view(0).unwrap();
    let e = pipeline.process(&view).unwrap_err().to_string();
    assert!(
        e.contains("frame 1") && e.contains(&view.name) && e.contains("unplugged"),
        "{e}"
    );
    assert_eq!(pipeline.frames(), 0);
    let bad = Preparation {
        min_score: 1.5,
        box_refine: None,
        positions: Positions::File,
    };
    let tracker = Box::new(motdetr_track::SortTracker::new(Default::default()).unwrap());
    let detector = Box::new(detector_fn(Input::TwoD, |_| Ok(Vec::new())));
    assert!(matches!(
        Pipeline::new(detector, tracker).with_rules(bad, 0.0),
        Err(EvalError::Option {
            field: "min_score",
            ..
        })
    ));
}

/// The same options give the same report; pose noise moves the maps of every row and the
/// tracks of the position rows only (from detections files the network is not re-run), and
/// `map_min_hits` leaves one-off false positives out of the map without touching a track.
#[test]
fn pose_noise_moves_the_maps_and_map_min_hits_drops_one_off_objects() {
    let data = data(CameraMode::Random);
    let dataset = Dataset::open(data).unwrap();
    let mut junk = oracle_detections(&dataset, "oracle", Input::ThreeD).unwrap();
    for (k, dets) in junk.views.values_mut().enumerate() {
        let Some(dim) = dets.first().map(|d| d.embedding.len()) else {
            continue;
        };
        // Seen once, far from the plant, with an embedding of its own (64 extra entries,
        // zero in the true detections): a new object for every tracker.
        let mut embedding = vec![0.0f32; dim + 64];
        embedding[dim + k % 64] = 1.0;
        for d in dets.iter_mut() {
            d.embedding.resize(dim + 64, 0.0);
        }
        dets.push(ViewDetection {
            bbox: [1.0, 1.0, 6.0, 6.0],
            score: 0.9,
            embedding,
            position: Some([5.0 + k as f64, 5.0, 5.0]),
        });
    }
    let mut o = options(data, ExperimentChoice::SyntheticRandom, vec![junk]);
    o.pose_noise = vec![0.05];
    let a = evaluate(&o, &mut Quiet).unwrap();
    let b = evaluate(&o, &mut Quiet).unwrap();
    assert_eq!(a.clean[0].reps, b.clean[0].reps);
    assert_eq!(a.noisy[0].1[0].reps, b.noisy[0].1[0].reps);
    let (clean, noisy) = (&a.clean[0].reps[0], &a.noisy[0].1[0].reps[0]);
    let motdetr = |r: &motdetr_eval::RepResult| r.methods[0].clone();
    assert_eq!(motdetr(clean).combined, motdetr(noisy).combined);
    assert!(motdetr(noisy).map.mean_error_m > motdetr(clean).map.mean_error_m);
    assert_eq!(noisy.t_noise, 0.05);

    o.pose_noise.clear();
    o.map_min_hits = 2;
    let twice = evaluate(&o, &mut Quiet).unwrap();
    let (all, kept) = (&a.clean[0].reps[0], &twice.clean[0].reps[0]);
    for (m, method) in a.methods.iter().enumerate() {
        if method.name.starts_with("SORT") {
            // SORT deletes a track unseen for 3 frames: its final map holds no one-off object.
            continue;
        }
        assert!(all.methods[m].map.spurious > 0, "{}", method.name);
        assert!(
            kept.methods[m].map.spurious < all.methods[m].map.spurious,
            "{}",
            method.name
        );
        assert_eq!(
            all.methods[m].combined, kept.methods[m].combined,
            "{}",
            method.name
        );
    }
}

#[test]
fn the_embedding_check_of_the_oracle_separates_every_identity() {
    let data = data(CameraMode::Robot);
    let dataset = Dataset::open(data).unwrap();
    let oracle = oracle_detections(&dataset, "oracle", Input::ThreeD).unwrap();
    let r = motdetr_eval::embedding::check(&oracle, &dataset, &[0.3, 0.8], 0.5).unwrap();
    assert_eq!(r.matched, r.detections);
    assert!(r.same_pairs > 0 && r.different_pairs > 0);
    assert!(r.same_quartiles[2] < 1e-9 && (r.different_quartiles[1] - 1.0).abs() < 1e-9);
    assert_eq!(r.gates, [(0.3, 1.0, 0.0), (0.8, 1.0, 0.0)]);
    assert_eq!(r.nearest.appearance_top1, 1.0);
    assert_eq!(r.nearest.position_top1, 1.0);
    let e = motdetr_eval::embedding::check(&oracle, &dataset, &[0.0], 0.5).unwrap_err();
    assert!(matches!(e, EvalError::Option { field: "gates", .. }), "{e}");
}

/// The PLY context cloud of a view: every k-th valid world point with its pixel's colour.
#[test]
fn coloured_cloud_takes_every_kth_valid_point_with_its_colour() {
    let dataset = Dataset::open(data(CameraMode::Random)).unwrap();
    let view = dataset.view(0).unwrap();
    let all = motdetr_eval::pipeline::coloured_cloud(&view, 1);
    let some = motdetr_eval::pipeline::coloured_cloud(&view, 4);
    assert!(!some.is_empty() && some.len() < all.len());
    let cloud = view.cloud_world().unwrap();
    let first = cloud
        .points()
        .iter()
        .position(motdetr_geometry::is_valid_point)
        .unwrap();
    assert_eq!(all[0].position, cloud.points()[first]);
    assert_eq!(all[0].colour[..], view.rgb.data[3 * first..3 * first + 3]);
}

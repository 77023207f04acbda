//! A tracker over a JSON Lines detections file, into an output folder (what `cargo xtask
//! track` runs): the folder check before any work ([`prepare_out`]), then [`run_file`]:
//! the detections and the optional merged cloud and true centres read, the tracker run
//! over every frame, the map scored against the true centres, and `tracker.txt`,
//! `map.json`, `map.ply` (and `map_eval.json`) written as one set.
//!
//! Errors ([`FileRunError`]) name the [`FileRun`] field or the file at fault, never a
//! command-line flag.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use crate::detections_file::{DetectionSequence, DetectionsFileError};
use crate::map::ObjectMap;
use crate::map_eval::{MapEvalError, MapEvaluation, evaluate_map};
use crate::outputs::{OUTPUT_FILES, OutputPaths, write_outputs_with};
use crate::ply::{CloudFileError, MAX_SUBDIVISIONS, PlyOptions, read_xyzrgb};
use crate::sequence::{SequenceError, SequenceOutput, run_sequence};
use crate::tracker::Tracker;

/// The file a run with true centres adds to the outputs.
pub const MAP_EVAL_FILE: &str = "map_eval.json";

/// Why a run over a file was refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum FileRunError {
    /// The output path is a file.
    #[error("{}: exists and is not a folder", dir.display())]
    NotAFolder { dir: PathBuf },
    /// The output folder holds an earlier run's outputs and replacing them was not asked for.
    #[error(
        "{}: already holds {} of an earlier run: nothing was written",
        dir.display(),
        files.join(", ")
    )]
    EarlierRun {
        dir: PathBuf,
        files: Vec<&'static str>,
    },
    /// A [`FileRun`] field out of range.
    #[error("setting `{field}` {message}")]
    Setting {
        field: &'static str,
        message: String,
    },
    #[error(transparent)]
    Detections(#[from] DetectionsFileError),
    #[error(transparent)]
    Cloud(#[from] CloudFileError),
    /// The true centres could not be read.
    #[error("{}: {message}", path.display())]
    Truth { path: PathBuf, message: String },
    #[error(transparent)]
    Sequence(#[from] SequenceError),
    #[error(transparent)]
    MapEval(#[from] MapEvalError),
    /// Writing the outputs into the folder failed.
    #[error("writing to {}: {source}", dir.display())]
    Write {
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A `.tmp` file a killed run left could not be removed.
    #[error("removing {} (left by a killed run): {source}", path.display())]
    Leftover {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl FileRunError {
    /// The message with [`FileRun`] fields written as `name(field)` (a program's flag
    /// names); every other error as [`std::fmt::Display`] writes it.
    pub fn render(&self, name: &dyn Fn(&'static str) -> String) -> String {
        match self {
            Self::Setting { field, message } => format!("{} {message}", name(field)),
            other => other.to_string(),
        }
    }
}

/// Every file a run writes into its output folder.
fn run_files() -> impl Iterator<Item = &'static str> + Clone {
    OUTPUT_FILES.iter().copied().chain([MAP_EVAL_FILE])
}

/// The temporary files of [`run_files`] ([`crate::io::tmp_path`]), which a killed run
/// leaves behind. A file of such a name is not provably this program's, so it counts as an
/// earlier run's output: refused without `overwrite`, removed with it.
const RUN_TMP_FILES: [&str; 4] = [
    "tracker.txt.tmp",
    "map.json.tmp",
    "map.ply.tmp",
    "map_eval.json.tmp",
];

/// Readies `dir` before any work: a file is refused; an earlier run's outputs, and the
/// `.tmp` files of their names a killed run leaves, are replaced only with `overwrite`
/// (refused, untouched, without it; other files are always left alone).
pub fn prepare_out(dir: &Path, overwrite: bool) -> Result<(), FileRunError> {
    if dir.exists() && !dir.is_dir() {
        return Err(FileRunError::NotAFolder {
            dir: dir.to_path_buf(),
        });
    }
    let existing: Vec<&'static str> = run_files()
        .chain(RUN_TMP_FILES)
        .filter(|n| dir.join(n).exists())
        .collect();
    if existing.is_empty() {
        return Ok(());
    }
    if !overwrite {
        return Err(FileRunError::EarlierRun {
            dir: dir.to_path_buf(),
            files: existing,
        });
    }
    // Writing truncates a leftover `.tmp` anyway; removing it now keeps a failed run from
    // leaving the old one beside the outputs.
    for n in RUN_TMP_FILES {
        let tmp = dir.join(n);
        if tmp.is_file() {
            std::fs::remove_file(&tmp)
                .map_err(|source| FileRunError::Leftover { path: tmp, source })?;
        }
    }
    Ok(())
}

/// What to run besides the tracker.
#[derive(Debug, Clone)]
pub struct FileRun {
    /// JSON Lines, one detection a line ([`DetectionSequence::read`]).
    pub detections: PathBuf,
    /// A merged point cloud for the PLY, `x y z r g b` per line.
    pub cloud: Option<PathBuf>,
    /// True object centres, a JSON array of `[x, y, z]`: the map is scored against them.
    pub truth: Option<PathBuf>,
    /// Largest distance (m) at which a map object matches a true centre.
    pub match_radius: f64,
    /// Map objects with fewer detections are left out of the score and the located count.
    pub map_min_hits: u32,
    pub ply: PlyOptions,
}

impl FileRun {
    /// Refuses a non-positive sphere radius, more icosphere subdivisions than
    /// [`MAX_SUBDIVISIONS`] (each quadruples the PLY's triangles) or a `map_min_hits` of 0.
    pub fn check(&self) -> Result<(), FileRunError> {
        let r = self.ply.sphere_radius;
        if !(r.is_finite() && r > 0.0) {
            return Err(FileRunError::Setting {
                field: "ply.sphere_radius",
                message: format!("{r} must be finite and > 0"),
            });
        }
        let s = self.ply.subdivisions;
        if s > MAX_SUBDIVISIONS {
            return Err(FileRunError::Setting {
                field: "ply.subdivisions",
                message: format!(
                    "{s} is above the most, {MAX_SUBDIVISIONS} (each step quadruples the \
                     spheres' triangles)"
                ),
            });
        }
        if self.map_min_hits == 0 {
            return Err(FileRunError::Setting {
                field: "map_min_hits",
                message: "must be at least 1 (1 keeps every map object)".into(),
            });
        }
        Ok(())
    }
}

/// What a run gave and wrote.
#[derive(Debug)]
pub struct FileRunResult {
    pub output: SequenceOutput,
    pub map: ObjectMap,
    /// Detections in the file.
    pub detections: usize,
    /// Map objects located in 3D with at least `map_min_hits` hits.
    pub located: usize,
    pub evaluation: Option<MapEvaluation>,
    pub paths: OutputPaths,
    /// `map_eval.json`, written with true centres.
    pub map_eval: Option<PathBuf>,
    /// An earlier run's `map_eval.json` removed (no true centres this time, so it would
    /// have scored another map).
    pub removed_stale: Option<PathBuf>,
}

/// The true object centres of [`FileRun::truth`]: a JSON array of `[x, y, z]`.
pub fn read_truth(path: &Path) -> Result<Vec<[f64; 3]>, FileRunError> {
    let err = |message: String| FileRunError::Truth {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| err(format!("expected a JSON array of [x, y, z]: {e}")))
}

/// Runs `tracker` over `run.detections` and writes its outputs into `out` (call
/// [`prepare_out`] first). The map's score is computed before anything is written, so
/// every output of the run lands in one set.
pub fn run_file(
    tracker: &mut dyn Tracker,
    run: &FileRun,
    out: &Path,
) -> Result<FileRunResult, FileRunError> {
    run.check()?;
    let sequence = DetectionSequence::read(&run.detections)?;
    sequence.check_needs(tracker.name(), tracker.needs())?;
    let cloud = match &run.cloud {
        Some(p) => read_xyzrgb(p)?,
        None => Vec::new(),
    };
    let truth: Option<Vec<Vector3<f64>>> = match &run.truth {
        Some(p) => Some(read_truth(p)?.into_iter().map(Vector3::from).collect()),
        None => None,
    };
    let output = run_sequence(tracker, &sequence)?;
    let map = tracker.map();
    let located = map.located(run.map_min_hits);
    let evaluation = match &truth {
        Some(truth) => Some(evaluate_map(&located, truth, run.match_radius)?),
        None => None,
    };
    let eval_text = evaluation.as_ref().map(|e| {
        let mut text = serde_json::to_string_pretty(e).expect("a map score serialises");
        text.push('\n');
        text
    });
    let extra: Vec<(&str, &[u8])> = eval_text
        .iter()
        .map(|t| (MAP_EVAL_FILE, t.as_bytes()))
        .collect();
    // An earlier run's score of another map goes with the new set's renames, so the new
    // outputs never stand beside it.
    let eval_path = out.join(MAP_EVAL_FILE);
    let removed_stale = (evaluation.is_none() && eval_path.exists()).then(|| eval_path.clone());
    let stale: &[&str] = if removed_stale.is_some() {
        &[MAP_EVAL_FILE]
    } else {
        &[]
    };
    let paths = write_outputs_with(out, &output.rows, &map, &cloud, &run.ply, &extra, stale)
        .map_err(|source| FileRunError::Write {
            dir: out.to_path_buf(),
            source,
        })?;
    Ok(FileRunResult {
        detections: sequence.detection_count(),
        located: located.len(),
        map_eval: evaluation.is_some().then_some(eval_path),
        output,
        map,
        evaluation,
        paths,
        removed_stale,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MotDetrConfig, MotDetrTracker, SortConfig, SortTracker};

    const LINES: &str = concat!(
        r#"{"frame": 1, "bbox": [10, 10, 20, 20], "score": 0.9, "embedding": [1.0, 0.0], "position": [0.0, 0.0, 1.0]}"#,
        "\n",
        r#"{"frame": 2, "bbox": [12, 10, 20, 20], "score": 0.9, "embedding": [1.0, 0.1], "position": [0.0, 0.0, 1.0]}"#,
        "\n",
        r#"{"frame": 2, "bbox": [60, 10, 20, 20], "score": 0.8, "embedding": [0.0, 1.0], "position": [0.3, 0.0, 1.0]}"#,
        "\n",
    );

    fn setup(dir: &Path) -> FileRun {
        let detections = dir.join("dets.jsonl");
        std::fs::write(&detections, LINES).unwrap();
        let truth = dir.join("truth.json");
        std::fs::write(&truth, "[[0.0, 0.0, 1.0], [0.3, 0.0, 1.0]]").unwrap();
        FileRun {
            detections,
            cloud: None,
            truth: Some(truth),
            match_radius: 0.05,
            map_min_hits: 1,
            ply: PlyOptions::default(),
        }
    }

    #[test]
    fn a_run_writes_its_set_and_a_rerun_replaces_it_only_when_asked() {
        let tmp = tempfile::tempdir().unwrap();
        let run = setup(tmp.path());
        let out = tmp.path().join("out");
        prepare_out(&out, false).unwrap();
        let mut tracker = MotDetrTracker::new(MotDetrConfig::default()).unwrap();
        let r = run_file(&mut tracker, &run, &out).unwrap();
        assert_eq!((r.output.frames, r.detections, r.located), (2, 3, 2));
        assert_eq!(r.map.objects.len(), 2);
        let e = r.evaluation.unwrap();
        assert_eq!((e.matched, e.spurious, e.missed), (2, 0, 0));
        assert_eq!(
            r.map_eval.as_deref(),
            Some(out.join(MAP_EVAL_FILE).as_path())
        );
        for f in run_files() {
            assert!(out.join(f).is_file(), "{f}");
        }
        std::fs::write(out.join("notes.txt"), b"mine").unwrap();

        let e = prepare_out(&out, false).unwrap_err();
        assert!(
            matches!(&e, FileRunError::EarlierRun { files, .. } if files.len() == 4),
            "{e}"
        );
        std::fs::write(out.join("tracker.txt.tmp"), b"1,1,").unwrap();
        let e = prepare_out(&out, false).unwrap_err();
        assert!(
            matches!(&e, FileRunError::EarlierRun { files, .. } if files.contains(&"tracker.txt.tmp")),
            "{e}"
        );
        prepare_out(&out, true).unwrap();
        assert!(
            !out.join("tracker.txt.tmp").exists(),
            "a killed run's file is removed"
        );
        let mut sort = SortTracker::new(SortConfig::default()).unwrap();
        let again = FileRun {
            truth: None,
            ..run.clone()
        };
        let r = run_file(&mut sort, &again, &out).unwrap();
        assert_eq!(r.removed_stale, Some(out.join(MAP_EVAL_FILE)));
        assert!(!out.join(MAP_EVAL_FILE).exists());
        assert_eq!(std::fs::read(out.join("notes.txt")).unwrap(), b"mine");

        let file = tmp.path().join("truth.json");
        assert!(matches!(
            prepare_out(&file, true),
            Err(FileRunError::NotAFolder { .. })
        ));
    }

    /// A `.tmp` of an output's name in a folder without outputs is not provably a killed
    /// run's: refused and kept without `overwrite`, removed with it.
    #[test]
    fn a_tmp_file_of_an_outputs_name_is_touched_only_with_overwrite() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("map.json.tmp"), b"mine").unwrap();
        std::fs::write(out.join("notes.tmp"), b"mine").unwrap();
        let e = prepare_out(&out, false).unwrap_err();
        assert!(
            matches!(&e, FileRunError::EarlierRun { files, .. } if files == &["map.json.tmp"]),
            "{e}"
        );
        assert_eq!(std::fs::read(out.join("map.json.tmp")).unwrap(), b"mine");
        prepare_out(&out, true).unwrap();
        assert!(!out.join("map.json.tmp").exists());
        assert!(
            out.join("notes.tmp").is_file(),
            "not an output's name: left alone"
        );
        let names: Vec<String> = run_files()
            .map(|n| crate::io::tmp_path(Path::new(n)).display().to_string())
            .collect();
        assert_eq!(
            names, RUN_TMP_FILES,
            "one .tmp per output, as the writer names them"
        );
    }

    #[test]
    fn bad_settings_and_inputs_are_refused_before_anything_is_written() {
        let tmp = tempfile::tempdir().unwrap();
        let run = setup(tmp.path());
        let out = tmp.path().join("out");
        let mut tracker = MotDetrTracker::new(MotDetrConfig::default()).unwrap();
        let flag =
            |f: &'static str| format!("--{}", f.rsplit('.').next().unwrap().replace('_', "-"));
        let mut bad = run.clone();
        bad.map_min_hits = 0;
        let e = run_file(&mut tracker, &bad, &out).unwrap_err();
        assert!(
            e.render(&flag)
                .starts_with("--map-min-hits must be at least 1"),
            "{e}"
        );
        let mut bad = run.clone();
        bad.ply.sphere_radius = f64::NAN;
        let e = run_file(&mut tracker, &bad, &out).unwrap_err();
        assert_eq!(
            e.render(&flag),
            "--sphere-radius NaN must be finite and > 0"
        );
        let mut bad = run.clone();
        bad.ply.subdivisions = 16;
        let e = run_file(&mut tracker, &bad, &out).unwrap_err();
        assert!(
            e.render(&flag)
                .starts_with("--subdivisions 16 is above the most, 6"),
            "{e}"
        );
        bad.ply.subdivisions = MAX_SUBDIVISIONS;
        bad.check().unwrap();
        let mut bad = run.clone();
        std::fs::write(tmp.path().join("t.json"), "{}").unwrap();
        bad.truth = Some(tmp.path().join("t.json"));
        let e = run_file(&mut tracker, &bad, &out).unwrap_err();
        assert!(
            e.to_string().contains("expected a JSON array of [x, y, z]"),
            "{e}"
        );
        let mut bad = run.clone();
        std::fs::write(&bad.detections, "{\"frame\": 1}\n").unwrap();
        bad.truth = None;
        assert!(matches!(
            run_file(&mut tracker, &bad, &out),
            Err(FileRunError::Detections(_))
        ));
        assert!(!out.exists(), "nothing is written");
    }
}

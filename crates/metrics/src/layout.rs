//! Evaluating files on disk: one GT/tracker pair, or TrackEval's MOTChallenge
//! folder layout.
//!
//! Folder layout (what TrackEval's `MotChallenge2DBox` reads with
//! `GT_LOC_FORMAT = '{gt_folder}/{seq}/gt/gt.txt'`):
//!
//! ```text
//! GT/<seq>/gt/gt.txt        ground truth of each sequence
//! GT/<seq>/seqinfo.ini      optional, `[Sequence] seqLength=N`
//! TR/<seq>.txt              the tracker's output for each GT sequence
//! ```
//!
//! Every sub-folder of `GT` is a sequence and must hold `gt/gt.txt`: TrackEval takes
//! its sequences from a seqmap and refuses a listed one without GT, so a sub-folder
//! without it is an error here (skipping it would drop a sequence from the combined
//! numbers in silence). Not sequences: `GT/seqmaps` (where TrackEval looks for its
//! seqmap when the GT folder is the sequences' folder), hidden folders (`.name`) and
//! plain files. A sequence without a tracker file is an error (as in TrackEval);
//! extra tracker files are ignored (`unmatched_tracker_files` lists them).
//! A sequence's length is its `seqinfo.ini` `seqLength`, else the caller's
//! default, else its last frame with a row. Sequences are evaluated in parallel
//! (rayon) and combined in name order.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::{Map, Value};

use crate::error::MetricsError;
use crate::mot::{self, MotResult};
use crate::motchallenge;

/// The files of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceFiles {
    pub name: String,
    pub gt: PathBuf,
    pub tracker: PathBuf,
    pub seqinfo: Option<PathBuf>,
}

/// Per-sequence results and their combination.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// In name order.
    pub sequences: Vec<(String, MotResult)>,
    /// TrackEval's `COMBINED_SEQ`.
    pub combined: MotResult,
}

impl Evaluation {
    /// `{"combined": {...}, "per_alpha": {...}, "sequences": {"<seq>": {"metrics", "per_alpha"}}}`,
    /// names and conventions as in the oracle's `expected.json`.
    pub fn to_json(&self) -> Value {
        let combined = self.combined.to_json();
        let sequences: Map<String, Value> = self
            .sequences
            .iter()
            .map(|(name, r)| (name.clone(), r.to_json()))
            .collect();
        serde_json::json!({
            "combined": combined["metrics"],
            "per_alpha": combined["per_alpha"],
            "sequences": sequences,
        })
    }
}

/// Columns of [`Evaluation::table`]: TrackEval's summary metrics.
pub const TABLE_COLUMNS: &[&str] = &[
    "HOTA", "DetA", "AssA", "LocA", "MOTA", "MOTP", "IDF1", "IDSW", "Frag", "MT", "ML", "CLR_FP",
    "CLR_FN", "IDs", "GT_IDs",
];

impl Evaluation {
    /// A text table, one row per sequence and a COMBINED row (TrackEval's combination),
    /// fractions shown as percentages, counts as integers.
    pub fn table(&self) -> String {
        let evaluation = self;
        let name_width = evaluation
            .sequences
            .iter()
            .map(|(n, _)| n.len())
            .chain(["COMBINED".len(), "sequence".len()])
            .max()
            .unwrap_or(8);
        let mut out = format!("{:<name_width$}", "sequence");
        for c in TABLE_COLUMNS {
            out.push_str(&format!(" {c:>8}"));
        }
        out.push('\n');
        let mut row = |name: &str, r: &MotResult| {
            let m = r.metrics();
            out.push_str(&format!("{name:<name_width$}"));
            for c in TABLE_COLUMNS {
                let v = m[*c];
                if mot::INTEGER_METRICS.contains(c) {
                    out.push_str(&format!(" {v:>8}"));
                } else {
                    out.push_str(&format!(" {:>8.3}", 100.0 * v));
                }
            }
            out.push('\n');
        };
        for (name, r) in &evaluation.sequences {
            row(name, r);
        }
        row("COMBINED", &evaluation.combined);
        out.push_str(
            "(HOTA..IDF1 in %; COMBINED is TrackEval's combination, not the mean of the rows)\n",
        );
        out
    }
}

/// Lists the sequences of a MOTChallenge GT folder and their tracker files.
pub fn discover(gt_root: &Path, tracker_root: &Path) -> Result<Vec<SequenceFiles>, MetricsError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| MetricsError::Io {
            path,
            cause: source,
        }
    };
    let mut names = Vec::new();
    let mut without_gt = Vec::new();
    for entry in std::fs::read_dir(gt_root).map_err(io(gt_root))? {
        let entry = entry.map_err(io(gt_root))?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if path.join("gt").join("gt.txt").is_file() {
            names.push(name);
        } else if path.is_dir() && name != "seqmaps" && !name.starts_with('.') {
            without_gt.push(path);
        }
    }
    without_gt.sort();
    if let Some(first) = without_gt.first() {
        let more = match without_gt.len() - 1 {
            0 => String::new(),
            n => format!(" ({n} more sub-folders like it)"),
        };
        return Err(MetricsError::Layout {
            path: first.clone(),
            message: format!(
                "a sub-folder of the ground truth without gt/gt.txt{more}: every sub-folder is \
                 a sequence (TrackEval too refuses a sequence of its seqmap without GT); add \
                 gt/gt.txt or move the folder out"
            ),
        });
    }
    if names.is_empty() {
        return Err(MetricsError::Layout {
            path: gt_root.to_path_buf(),
            message: "no sequence folders with gt/gt.txt (expected GT/<seq>/gt/gt.txt)".into(),
        });
    }
    if !tracker_root.is_dir() {
        return Err(MetricsError::Layout {
            path: tracker_root.to_path_buf(),
            message: "tracker folder does not exist (expected TR/<seq>.txt)".into(),
        });
    }
    names.sort();
    names
        .into_iter()
        .map(|name| {
            let seq_dir = gt_root.join(&name);
            let tracker = tracker_root.join(format!("{name}.txt"));
            if !tracker.is_file() {
                return Err(MetricsError::MissingTrackerSequence {
                    sequence: name,
                    path: tracker,
                });
            }
            let seqinfo = Some(seq_dir.join("seqinfo.ini")).filter(|p| p.is_file());
            Ok(SequenceFiles {
                gt: seq_dir.join("gt").join("gt.txt"),
                tracker,
                seqinfo,
                name,
            })
        })
        .collect()
}

/// The `.txt` files of a tracker folder that name no sequence of the GT folder, sorted.
/// TrackEval scores the GT's sequences only and passes over these silently; a caller can
/// say so (`xtask metrics` warns), as such a file is usually a misnamed or stray one.
pub fn unmatched_tracker_files(gt_root: &Path, tracker_root: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(tracker_root) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "txt"))
        .filter(|p| {
            p.file_stem()
                .is_some_and(|stem| !gt_root.join(stem).join("gt").join("gt.txt").is_file())
        })
        .collect();
    out.sort();
    out
}

/// Reads and evaluates one sequence. Errors are wrapped with the sequence's name.
pub fn evaluate_files(
    files: &SequenceFiles,
    default_num_frames: Option<usize>,
) -> Result<MotResult, MetricsError> {
    let run = || -> Result<MotResult, MetricsError> {
        let num_frames = match &files.seqinfo {
            Some(p) => Some(motchallenge::read_seqinfo(p)?.seq_length),
            None => default_num_frames,
        };
        let (gt, tracker) = rayon::join(
            || motchallenge::read_file_with_lines(&files.gt),
            || motchallenge::read_tracker_file_with_lines(&files.tracker),
        );
        let ((gt, gt_lines), (tracker, tracker_lines)) = (gt?, tracker?);
        mot::evaluate_sequence(&gt, &tracker, num_frames).map_err(|e| match e {
            // The rows came from files: name the file and its 1-based line, not the
            // row's 0-based index.
            MetricsError::FrameOutOfRange {
                side,
                index,
                frame,
                num_frames,
                ..
            } => {
                let (path, lines) = match side {
                    crate::error::Side::GroundTruth => (&files.gt, &gt_lines),
                    crate::error::Side::Tracker => (&files.tracker, &tracker_lines),
                };
                MetricsError::Parse {
                    source_name: path.display().to_string(),
                    line: lines.get(index).map_or(index + 1, |&l| l as usize),
                    message: format!(
                        "frame {frame} is after the sequence's last frame {num_frames} \
                         ({})",
                        if files.seqinfo.is_some() {
                            "seqLength in seqinfo.ini"
                        } else if default_num_frames.is_some() {
                            "--num-frames"
                        } else {
                            "the last frame with a box"
                        }
                    ),
                }
            }
            other => other,
        })
    };
    run().map_err(|e| MetricsError::Sequence {
        sequence: files.name.clone(),
        source: Box::new(e),
    })
}

/// Evaluates sequences in parallel and combines them.
pub fn evaluate_all(
    sequences: &[SequenceFiles],
    default_num_frames: Option<usize>,
) -> Result<Evaluation, MetricsError> {
    let results: Vec<MotResult> = sequences
        .par_iter()
        .map(|s| evaluate_files(s, default_num_frames))
        .collect::<Result<_, _>>()?;
    let combined = mot::combine(&results);
    Ok(Evaluation {
        sequences: sequences
            .iter()
            .map(|s| s.name.clone())
            .zip(results)
            .collect(),
        combined,
    })
}

/// `gt` and `tracker` are two files (one sequence named after the GT file's
/// stem) or two folders in the layout above.
pub fn evaluate_paths(
    gt: &Path,
    tracker: &Path,
    num_frames: Option<usize>,
) -> Result<Evaluation, MetricsError> {
    let sequences = if gt.is_dir() {
        discover(gt, tracker)?
    } else if gt.is_file() {
        if !tracker.is_file() {
            return Err(MetricsError::Layout {
                path: tracker.to_path_buf(),
                message: "GT is a file, so the tracker must be a file too".into(),
            });
        }
        let name = gt.file_stem().map_or_else(
            || "sequence".to_string(),
            |s| s.to_string_lossy().into_owned(),
        );
        vec![SequenceFiles {
            name,
            gt: gt.to_path_buf(),
            tracker: tracker.to_path_buf(),
            seqinfo: None,
        }]
    } else {
        return Err(MetricsError::Layout {
            path: gt.to_path_buf(),
            message: "ground truth is neither a file nor a folder".into(),
        });
    };
    evaluate_all(&sequences, num_frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(path: &Path, text: &str) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }

    #[test]
    fn the_table_has_every_sequence_and_the_combination() {
        let dir = tempfile::tempdir().unwrap();
        let (gt, tr) = (dir.path().join("gt"), dir.path().join("tr"));
        for seq in ["long-sequence-name", "b"] {
            write(
                &gt.join(format!("{seq}/gt/gt.txt")),
                "1,1,0,0,10,10
2,1,1,0,10,10
",
            );
            write(
                &tr.join(format!("{seq}.txt")),
                "1,5,0,0,10,10
2,5,1,0,10,10
",
            );
        }
        let t = evaluate_paths(&gt, &tr, None).unwrap().table();
        let lines: Vec<&str> = t.lines().collect();
        assert!(lines[0].starts_with("sequence           ") && lines[0].contains("HOTA"));
        assert!(lines[1].starts_with("b ") && lines[2].starts_with("long-sequence-name "));
        assert!(lines[3].starts_with("COMBINED "), "{t}");
        // A perfect tracker: HOTA 100 %, one ID, no switches.
        let cols: Vec<&str> = lines[3].split_whitespace().collect();
        assert_eq!(cols[1], "100.000", "{t}");
        assert_eq!(cols[8], "0", "IDSW: {t}");
        assert_eq!(lines.len(), 5);
    }

    /// A box after the sequence's last frame names its file and 1-based line (blank lines
    /// counted), not the row's index.
    #[test]
    fn a_frame_after_the_sequence_names_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let (gt, tr) = (dir.path().join("gt"), dir.path().join("tr"));
        write(&gt.join("a/gt/gt.txt"), "1,1,0,0,1,1\n");
        write(&gt.join("a/seqinfo.ini"), "[Sequence]\nseqLength=2\n");
        write(
            &tr.join("a.txt"),
            "1,1,0,0,1,1\n\n2,1,0,0,1,1\n3,1,0,0,1,1\n",
        );
        let e = evaluate_paths(&gt, &tr, None).unwrap_err().to_string();
        assert!(
            e.contains(&format!("{}:4:", tr.join("a.txt").display()))
                && e.contains("frame 3")
                && e.contains("seqLength"),
            "{e}"
        );
    }

    /// A GT sub-folder without gt/gt.txt is an error naming it, not a sequence
    /// dropped in silence; `seqmaps/`, hidden folders and files are not sequences.
    #[test]
    fn a_gt_folder_without_gt_txt_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let (gt, tr) = (dir.path().join("gt"), dir.path().join("tr"));
        write(&gt.join("a/gt/gt.txt"), "1,1,0,0,1,1\n");
        write(&gt.join("seqmaps/MOT17-train.txt"), "name\na\n");
        write(&gt.join(".cache/x"), "");
        write(&gt.join("README.md"), "");
        write(&tr.join("a.txt"), "1,1,0,0,1,1\n");
        assert_eq!(evaluate_paths(&gt, &tr, None).unwrap().sequences.len(), 1);
        write(&gt.join("c/seqinfo.ini"), "[Sequence]\nseqLength=2\n");
        write(&gt.join("b/gt/gt.txt.gz"), "");
        let e = evaluate_paths(&gt, &tr, None).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: ", gt.join("b").display()))
                && e.contains("without gt/gt.txt (1 more")
                && e.contains("TrackEval"),
            "{e}"
        );
    }

    #[test]
    fn tracker_files_without_a_gt_sequence_are_listed() {
        let dir = tempfile::tempdir().unwrap();
        let (gt, tr) = (dir.path().join("gt"), dir.path().join("tr"));
        write(&gt.join("a/gt/gt.txt"), "1,1,0,0,1,1\n");
        write(&tr.join("a.txt"), "1,1,0,0,1,1\n");
        write(&tr.join("b.txt"), "1,1,0,0,1,1\n");
        write(&tr.join("notes.md"), "");
        assert_eq!(unmatched_tracker_files(&gt, &tr), [tr.join("b.txt")]);
        // Scoring is unchanged: the GT's sequences only.
        let e = evaluate_paths(&gt, &tr, None).unwrap();
        assert_eq!(e.sequences.len(), 1);
    }

    #[test]
    fn folder_layout_with_and_without_seqinfo() {
        let dir = tempfile::tempdir().unwrap();
        let (gt, tr) = (dir.path().join("gt"), dir.path().join("tr"));
        write(
            &gt.join("a/gt/gt.txt"),
            "1,1,0,0,10,10,1,-1,-1,-1\n2,1,0,0,10,10,1,-1,-1,-1\n",
        );
        write(&gt.join("a/seqinfo.ini"), "[Sequence]\nseqLength=5\n");
        write(&gt.join("b/gt/gt.txt"), "1,1,0,0,10,10,1,-1,-1,-1\n");
        write(&tr.join("a.txt"), "1,3,0,0,10,10,1,-1,-1,-1\n");
        write(&tr.join("b.txt"), "");
        write(&tr.join("unused.txt"), "garbage");
        let e = evaluate_paths(&gt, &tr, Some(9)).unwrap();
        let names: Vec<&str> = e.sequences.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        assert_eq!(e.sequences[0].1.clear.frames, 5);
        assert_eq!(e.combined.clear.tp, 1);
        assert_eq!(e.combined.clear.fn_, 2);
        let j = e.to_json();
        assert_eq!(j["combined"]["CLR_TP"], 1);
        assert_eq!(j["sequences"]["b"]["metrics"]["CLR_FN"], 1);
        assert_eq!(j["per_alpha"]["alpha"].as_array().unwrap().len(), 19);

        std::fs::remove_file(tr.join("b.txt")).unwrap();
        let err = evaluate_paths(&gt, &tr, None).unwrap_err().to_string();
        assert!(err.contains("sequence b") && err.contains("b.txt"), "{err}");
    }

    #[test]
    fn file_pair_and_errors_name_the_sequence() {
        let dir = tempfile::tempdir().unwrap();
        let (gt, tr) = (dir.path().join("seq7.txt"), dir.path().join("t.txt"));
        write(&gt, "1,1,0,0,10,10\n");
        write(&tr, "3,1,0,0,10,10\n");
        let e = evaluate_paths(&gt, &tr, None).unwrap();
        assert_eq!(e.sequences[0].0, "seq7");
        assert_eq!(e.combined.clear.frames, 3);
        let err = evaluate_paths(&gt, &tr, Some(2)).unwrap_err().to_string();
        assert!(err.contains("seq7") && err.contains("frame 3"), "{err}");
        write(&tr, "1,1,0,0,10\n");
        let err = evaluate_paths(&gt, &tr, None).unwrap_err().to_string();
        assert!(err.contains("t.txt:1"), "{err}");
        // The tracker's class column is checked as TrackEval does (the GT's is not).
        write(&gt, "1,1,0,0,10,10,1,2,1\n");
        write(&tr, "1,1,0,0,10,10,1,-1,-1,-1\n1,2,0,0,10,10,1,2,-1,-1\n");
        let err = evaluate_paths(&gt, &tr, None).unwrap_err().to_string();
        assert!(
            err.contains("seq7") && err.contains("t.txt:2: class (column 8) is 2"),
            "{err}"
        );
    }
}

//! The paper's three tracking experiments, built from a dataset's test views.
//!
//! # What the paper does (section "Tracking performance") and what we do
//! * **Real-Sort**: the real test plant was recorded as two sequences of 600 frames, one
//!   per distance (40 and 60 cm); from each, 100 random viewpoints are drawn and sorted to
//!   minimise frame-to-frame distance (a low-frame-rate video). Ours: the *pools* are the
//!   test views on the robot-like path (`capture` = `robot_path`, or unset) grouped by
//!   their capture sequence (image `seq`; the plant when unset) — with our synthetic data
//!   standing in for the real set, one pool per test plant and path distance. Each pool
//!   gives one sequence of `len` views drawn without replacement, ordered by
//!   [`crate::tour::short_path_order`] on the camera centres (nearest neighbour from every
//!   start, then 2-opt; the paper's ordering code is not public).
//! * **Real-Random**: "similarly", 100 viewpoints per pool, not sorted. Ours: the same pools
//!   as Real-Sort, the drawn order kept (so the two differ only in the ordering).
//! * **Synthetic-Random**: 100 random, unordered frames from the pool of each synthetic test
//!   plant's random 5-DoF viewpoints. Ours: test views with `capture` = `random_5dof` (or
//!   unset), one pool per plant.
//! * Each experiment is repeated five times with different random draws (`reps`); the paper
//!   compares trackers with a t-test over the repetitions, so each repetition is its own
//!   TrackEval benchmark.
//!
//! A pool smaller than `len` gives a shorter sequence (all its views; the manifest records
//! the length); an empty experiment is an error.
//!
//! # Randomness
//! The draw of repetition `r` from pool `p` uses `ChaCha8Rng` seeded with
//! `mix_seed(mix_seed(seed, r), stable_hash(p))`: the same seed gives identical files, and
//! adding a pool does not change the others.
//!
//! # Output (per repetition `r` = 1..=reps, bench = `<experiment>-r<r>`)
//! ```text
//! OUT/<bench>/gt/<seq>/gt/gt.txt, OUT/<bench>/gt/<seq>/seqinfo.ini   (mot_gt.rs)
//! OUT/<bench>/seqmaps/<bench>.txt
//! OUT/<bench>/sequences.json      which dataset views form each sequence, frame by frame
//! OUT/<experiment>.json           the list of benches and the options
//! ```
//! GT ids are the annotations' `track_id` (unique within a plant).

use crate::TOMATO_CATEGORY_ID;
use crate::atomic::write_atomic;
use crate::coco::SeqId;
use crate::dataset::Dataset;
use crate::error::{DataError, Result};
use crate::mot_gt::{GtRow, SeqInfo, write_seqmap, write_sequence_gt};
use crate::replace::{replace_dir, sibling};
use crate::split::{mix_seed, stable_hash};
use crate::tour::short_path_order;
use crate::view::{CaptureKind, Split};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One of the paper's tracking experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Experiment {
    RealSort,
    RealRandom,
    SyntheticRandom,
}

impl Experiment {
    pub const ALL: [Experiment; 3] = [
        Experiment::RealSort,
        Experiment::RealRandom,
        Experiment::SyntheticRandom,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Experiment::RealSort => "real-sort",
            Experiment::RealRandom => "real-random",
            Experiment::SyntheticRandom => "synthetic-random",
        }
    }

    /// Whether the drawn views are re-ordered by camera position.
    pub fn is_sorted(self) -> bool {
        self == Experiment::RealSort
    }

    /// The capture kind this experiment draws from (views with no `capture` also qualify).
    pub fn capture(self) -> CaptureKind {
        match self {
            Experiment::RealSort | Experiment::RealRandom => CaptureKind::RobotPath,
            Experiment::SyntheticRandom => CaptureKind::Random5Dof,
        }
    }
}

impl std::fmt::Display for Experiment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Experiment {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Experiment::ALL
            .into_iter()
            .find(|e| e.as_str() == s)
            .ok_or_else(|| {
                format!("unknown experiment `{s}` (real-sort, real-random, synthetic-random)")
            })
    }
}

/// How many sequences, how long, which seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SequenceOptions {
    pub experiment: Experiment,
    /// Repetitions (the paper: 5).
    pub reps: usize,
    /// Views per sequence (the paper: 100).
    pub len: usize,
    pub seed: u64,
}

/// One sequence: dataset view indices in frame order (frame 1 first).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SequenceSpec {
    pub name: String,
    pub pool: String,
    pub views: Vec<usize>,
}

/// The sequences of one repetition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Repetition {
    /// 1-based.
    pub index: usize,
    pub sequences: Vec<SequenceSpec>,
}

impl Repetition {
    /// `<experiment>-r<index>`: the TrackEval benchmark folder name.
    pub fn bench_name(&self, experiment: Experiment) -> String {
        format!("{}-r{}", experiment.as_str(), self.index)
    }
}

/// Replaces characters TrackEval paths should not hold by `_`.
pub fn sanitise_name(s: &str) -> String {
    let t: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if t.is_empty() { "_".into() } else { t }
}

/// The pools of an experiment: pool name -> dataset view indices (ascending).
pub fn pools(dataset: &Dataset, experiment: Experiment) -> BTreeMap<String, Vec<usize>> {
    let mut out: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for i in 0..dataset.len() {
        let im = dataset.image(i);
        if im.split != Some(Split::Test) {
            continue;
        }
        if im.capture.is_some_and(|c| c != experiment.capture()) {
            continue;
        }
        let plant = im.plant.clone().unwrap_or_default();
        let key = match (experiment, &im.seq) {
            (Experiment::SyntheticRandom, _) | (_, None) => plant,
            (_, Some(seq)) => seq.to_string(),
        };
        out.entry(sanitise_name(&key)).or_default().push(i);
    }
    out
}

/// The most repetitions one call builds: every repetition's sequences are held in memory
/// and written as a folder of their own (the paper runs 5).
pub const MAX_REPETITIONS: usize = 10_000;

/// Draws (and for Real-Sort, orders) the sequences of every repetition.
pub fn build_sequences(dataset: &Dataset, options: &SequenceOptions) -> Result<Vec<Repetition>> {
    let pools = pools(dataset, options.experiment);
    if pools.is_empty() {
        return Err(DataError::invalid(
            dataset.dir(),
            "split",
            format!(
                "no test views for {} (needs images with split `test` and capture `{}` or no capture)",
                options.experiment,
                serde_json::to_value(options.experiment.capture())
                    .ok()
                    .and_then(|v| v.as_str().map(String::from))
                    .unwrap_or_default()
            ),
        ));
    }
    if options.len == 0 {
        return Err(DataError::invalid(
            dataset.dir(),
            "len",
            "must be at least 1",
        ));
    }
    if options.reps == 0 || options.reps > MAX_REPETITIONS {
        return Err(DataError::invalid(
            dataset.dir(),
            "reps",
            format!("{} is not in [1, {MAX_REPETITIONS}]", options.reps),
        ));
    }
    let mut reps = Vec::with_capacity(options.reps);
    for r in 1..=options.reps {
        let mut sequences = Vec::with_capacity(pools.len());
        for (pool, members) in &pools {
            let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(
                mix_seed(options.seed, r as u64),
                stable_hash(pool),
            ));
            let mut drawn = members.clone();
            drawn.shuffle(&mut rng);
            drawn.truncate(options.len);
            if options.experiment.is_sorted() {
                let mut centres = Vec::with_capacity(drawn.len());
                for &i in &drawn {
                    let c = dataset.camera(i)?.pose.centre();
                    centres.push([c.x, c.y, c.z]);
                }
                let order = short_path_order(&centres);
                drawn = order.into_iter().map(|k| drawn[k]).collect();
            }
            sequences.push(SequenceSpec {
                name: pool.clone(),
                pool: pool.clone(),
                views: drawn,
            });
        }
        reps.push(Repetition {
            index: r,
            sequences,
        });
    }
    Ok(reps)
}

/// `sequences.json` of a benchmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceManifest {
    pub experiment: Experiment,
    pub repetition: usize,
    pub seed: u64,
    pub requested_len: usize,
    /// The dataset folder as given to the builder.
    pub dataset: String,
    pub dataset_name: String,
    pub sequences: Vec<SequenceEntry>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceEntry {
    pub name: String,
    pub pool: String,
    pub length: usize,
    pub frames: Vec<FrameEntry>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameEntry {
    /// 1-based, as in gt.txt.
    pub frame: u32,
    /// The view name (file stem) in the dataset.
    pub view: String,
    pub image_id: u64,
}

impl SequenceManifest {
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = crate::atomic::read_bytes(path)?;
        serde_json::from_slice(&bytes).map_err(|e| DataError::json(path, e))
    }
}

/// `OUT/<experiment>.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentIndex {
    pub options: SequenceOptions,
    pub benches: Vec<String>,
}

/// The ground-truth rows of one sequence. Errors when the views' annotations use more than
/// one identity namespace (`seq`), since their track ids could then collide.
pub fn sequence_gt_rows(dataset: &Dataset, seq: &SequenceSpec) -> Result<Vec<GtRow>> {
    let mut rows = Vec::new();
    let mut namespace: Option<SeqId> = None;
    for (f, &i) in seq.views.iter().enumerate() {
        for a in dataset.annotations(i) {
            if a.category_id != TOMATO_CATEGORY_ID || a.bbox[2] <= 0.0 || a.bbox[3] <= 0.0 {
                continue;
            }
            match &namespace {
                None => namespace = Some(a.seq.clone()),
                Some(ns) if *ns != a.seq => {
                    return Err(DataError::invalid(
                        dataset.dir(),
                        format!("annotation {}.seq", a.id),
                        format!(
                            "sequence `{}` mixes identity namespaces `{ns}` and `{}`",
                            seq.name, a.seq
                        ),
                    ));
                }
                _ => {}
            }
            rows.push(GtRow {
                frame: f as u32 + 1,
                id: a.track_id,
                bbox: a.bbox,
                visibility: a.visible_fraction.unwrap_or(1.0),
            });
        }
    }
    Ok(rows)
}

/// The entries of `out` that [`write_sequences`] would replace: the benchmark folders of
/// `reps` and the experiment's index file that are already there (a caller refuses them
/// unless the user asked to overwrite).
pub fn taken_outputs(out: &Path, reps: &[Repetition], experiment: Experiment) -> Vec<String> {
    reps.iter()
        .map(|r| r.bench_name(experiment))
        .chain([format!("{experiment}.json")])
        .filter(|name| out.join(name).exists())
        .collect()
}

/// Writes every repetition's benchmark under `out` (see the module docs); returns the
/// benchmark folders.
///
/// Everything is checked before anything is written: every sequence and its ground truth,
/// and every output of the same name already in `out`, which must be this function's own
/// (an index that reads as an [`ExperimentIndex`]; a benchmark folder whose `sequences.json`
/// reads as this experiment's repetition, its `gt/` holding nothing but sequence folders
/// of [`write_sequence_gt`]'s files). Anything else is refused, naming it, and left alone.
///
/// A new benchmark folder is built in a temporary sibling (`.<bench>.writing`) and renamed
/// into place. In an earlier one, `gt/` is built as `.gt.writing` and swapped in whole, so
/// that no sequence of the earlier draw (or dataset) stays beside the new ones, and the
/// seqmap and `sequences.json` are replaced; what else the folder holds (an evaluation's
/// `trackers/` and `metrics.json`, a user's files) is left as it was.
pub fn write_sequences(
    dataset: &Dataset,
    reps: &[Repetition],
    options: &SequenceOptions,
    out: &Path,
) -> Result<Vec<PathBuf>> {
    let ipath = out.join(format!("{}.json", options.experiment));
    if std::fs::symlink_metadata(&ipath).is_ok() {
        let ours = crate::atomic::read_bytes(&ipath)
            .ok()
            .is_some_and(|b| serde_json::from_slice::<ExperimentIndex>(&b).is_ok());
        if !ours {
            return Err(DataError::invalid(
                &ipath,
                "out",
                "exists and is not an earlier sequences index: nothing was written; move it \
                 away or choose another folder",
            ));
        }
    }
    for rep in reps {
        check_bench_out(out, rep, options.experiment)?;
        let bdir = out.join(rep.bench_name(options.experiment));
        for seq in &rep.sequences {
            if seq.views.is_empty() {
                return Err(DataError::invalid(
                    &bdir,
                    "sequence",
                    format!("`{}` is empty", seq.name),
                ));
            }
            sequence_gt_rows(dataset, seq)?;
        }
    }
    let mut benches = Vec::new();
    for rep in reps {
        benches.push(write_bench(dataset, rep, options, out)?);
    }
    let index = ExperimentIndex {
        options: *options,
        benches: reps
            .iter()
            .map(|r| r.bench_name(options.experiment))
            .collect(),
    };
    write_atomic(
        &ipath,
        &serde_json::to_vec_pretty(&index).map_err(|e| DataError::json(&ipath, e))?,
    )?;
    Ok(benches)
}

/// Refuses a benchmark folder (or a temporary folder of its name) in `out` that
/// [`write_sequences`] would replace but did not write (its docs).
fn check_bench_out(out: &Path, rep: &Repetition, experiment: Experiment) -> Result<()> {
    let bench = rep.bench_name(experiment);
    let bdir = out.join(&bench);
    let refuse = |path: &Path, why: &str| {
        Err(DataError::invalid(
            path,
            "out",
            format!(
                "{why}, so it is not of an earlier sequences output: nothing was written; \
                 move it away or choose another folder"
            ),
        ))
    };
    let staged = sibling(&bdir, "writing");
    if std::fs::symlink_metadata(&staged).is_ok()
        && let Some(foreign) = foreign_in_staged_bench(&staged, &bench)?
    {
        return refuse(&foreign, "is not a file sequences writes");
    }
    let Ok(meta) = std::fs::symlink_metadata(&bdir) else {
        return Ok(());
    };
    if !meta.is_dir() {
        return refuse(&bdir, "is not a folder");
    }
    let mpath = bdir.join("sequences.json");
    let manifest = crate::atomic::read_bytes(&mpath)
        .ok()
        .and_then(|b| serde_json::from_slice::<SequenceManifest>(&b).ok());
    if !manifest.is_some_and(|m| m.experiment == experiment && m.repetition == rep.index) {
        return refuse(
            &bdir,
            &format!(
                "holds no sequences.json of {experiment} repetition {}",
                rep.index
            ),
        );
    }
    let gt = bdir.join("gt");
    for dir in [
        gt.clone(),
        sibling(&gt, "writing"),
        sibling(&gt, "replaced"),
    ] {
        match std::fs::symlink_metadata(&dir) {
            Err(_) => {}
            Ok(m) if !m.is_dir() => return refuse(&dir, "is not a folder"),
            Ok(_) => {
                if let Some(foreign) = foreign_in_gt(&dir)? {
                    return refuse(&foreign, "is not a file sequences writes");
                }
            }
        }
    }
    Ok(())
}

/// Writes one repetition's benchmark folder (see [`write_sequences`]).
fn write_bench(
    dataset: &Dataset,
    rep: &Repetition,
    options: &SequenceOptions,
    out: &Path,
) -> Result<PathBuf> {
    let bench = rep.bench_name(options.experiment);
    let bdir = out.join(&bench);
    let earlier = bdir.is_dir();
    // A new folder is built whole beside its place; an earlier one gets a new gt/.
    let (root, gt_root) = if earlier {
        (bdir.clone(), sibling(&bdir.join("gt"), "writing"))
    } else {
        let staged = sibling(&bdir, "writing");
        (staged.clone(), staged.join("gt"))
    };
    let stale = if earlier { &gt_root } else { &root };
    if stale.exists() {
        // An interrupted run's, checked to be of this layout (check_bench_out).
        std::fs::remove_dir_all(stale).map_err(|e| DataError::io(stale, e))?;
    }
    let written = (|| -> Result<()> {
        let mut entries = Vec::new();
        for seq in &rep.sequences {
            let im = dataset.image(seq.views[0]);
            let info = SeqInfo {
                length: seq.views.len() as u32,
                width: im.width,
                height: im.height,
            };
            write_sequence_gt(&gt_root, &seq.name, info, &sequence_gt_rows(dataset, seq)?)?;
            entries.push(SequenceEntry {
                name: seq.name.clone(),
                pool: seq.pool.clone(),
                length: seq.views.len(),
                frames: seq
                    .views
                    .iter()
                    .enumerate()
                    .map(|(f, &i)| FrameEntry {
                        frame: f as u32 + 1,
                        view: dataset.name(i),
                        image_id: dataset.image(i).id,
                    })
                    .collect(),
            });
        }
        // `Repetition` is public: one without sequences still gets an (empty) gt/ to swap in.
        std::fs::create_dir_all(&gt_root).map_err(|e| DataError::io(&gt_root, e))?;
        if earlier {
            replace_dir(&gt_root, &bdir.join("gt"))?;
        }
        let names: Vec<String> = rep.sequences.iter().map(|s| s.name.clone()).collect();
        write_seqmap(&root.join("seqmaps").join(format!("{bench}.txt")), &names)?;
        let manifest = SequenceManifest {
            experiment: options.experiment,
            repetition: rep.index,
            seed: options.seed,
            requested_len: options.len,
            dataset: dataset.dir().display().to_string(),
            dataset_name: dataset.manifest().name.clone(),
            sequences: entries,
        };
        let mpath = root.join("sequences.json");
        write_atomic(
            &mpath,
            &serde_json::to_vec_pretty(&manifest).map_err(|e| DataError::json(&mpath, e))?,
        )?;
        if !earlier {
            replace_dir(&root, &bdir)?;
        }
        Ok(())
    })();
    if written.is_err() {
        let _ = std::fs::remove_dir_all(if earlier { &gt_root } else { &root });
    }
    written.map(|()| bdir)
}

/// The entries of `dir` as (name, path, type; not following links), sorted; a name that
/// is not UTF-8 comes as `None`.
fn entries(dir: &Path) -> Result<Vec<(Option<String>, PathBuf, std::fs::FileType)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))? {
        let e = e.map_err(|e| DataError::io(dir, e))?;
        let t = e.file_type().map_err(|err| DataError::io(&e.path(), err))?;
        out.push((e.file_name().to_str().map(String::from), e.path(), t));
    }
    out.sort_by(|a, b| a.1.cmp(&b.1));
    Ok(out)
}

/// The first entry of `dir` (sorted) that is not a plain file named one of `names`.
fn first_not_named_file(dir: &Path, names: &[&str]) -> Result<Option<PathBuf>> {
    Ok(entries(dir)?
        .into_iter()
        .find(|(n, _, t)| !(t.is_file() && n.as_deref().is_some_and(|n| names.contains(&n))))
        .map(|(_, path, _)| path))
}

/// The first entry of a `gt/` folder that [`write_sequence_gt`] does not write (a sequence
/// folder holding only `gt/gt.txt` and `seqinfo.ini`, or their temporary files).
fn foreign_in_gt(gt: &Path) -> Result<Option<PathBuf>> {
    for (_, seq, t) in entries(gt)? {
        if !t.is_dir() {
            return Ok(Some(seq));
        }
        for (name, path, t) in entries(&seq)? {
            let ours = match name.as_deref() {
                Some("seqinfo.ini" | "seqinfo.ini.tmp") => t.is_file(),
                Some("gt") if t.is_dir() => {
                    if let Some(inner) = first_not_named_file(&path, &["gt.txt", "gt.txt.tmp"])? {
                        return Ok(Some(inner));
                    }
                    true
                }
                _ => false,
            };
            if !ours {
                return Ok(Some(path));
            }
        }
    }
    Ok(None)
}

/// The first entry of an interrupted run's `.<bench>.writing` folder that [`write_bench`]
/// does not write.
fn foreign_in_staged_bench(dir: &Path, bench: &str) -> Result<Option<PathBuf>> {
    if !std::fs::symlink_metadata(dir).is_ok_and(|m| m.is_dir()) {
        return Ok(Some(dir.to_path_buf()));
    }
    let seqmap = format!("{bench}.txt");
    let seqmap_tmp = format!("{bench}.txt.tmp");
    for (name, path, t) in entries(dir)? {
        let ours = match name.as_deref() {
            Some("sequences.json" | "sequences.json.tmp") => t.is_file(),
            Some("gt") if t.is_dir() => match foreign_in_gt(&path)? {
                Some(foreign) => return Ok(Some(foreign)),
                None => true,
            },
            Some("seqmaps") if t.is_dir() => {
                if let Some(inner) = first_not_named_file(&path, &[&seqmap, &seqmap_tmp])? {
                    return Ok(Some(inner));
                }
                true
            }
            _ => false,
        };
        if !ours {
            return Ok(Some(path));
        }
    }
    Ok(None)
}

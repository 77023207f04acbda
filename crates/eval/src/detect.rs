//! (feature `model`) A trained network as a detector: once over every test view of a
//! dataset, into a per-view detections file ([`detect_test_views`]), or view by view in the
//! online [`crate::Pipeline`] ([`ModelDetector`]).
//!
//! Detection is per view, not per sequence, so one pass serves all experiments and
//! repetitions. With pose noise, each level gets its own pass: every view's camera pose is
//! perturbed by the paper's 6-DoF Gaussian before the cloud is built, so the network sees the
//! noisy XYZ image and the 3D positions come from the noisy cloud, as in the paper's Table 6.
//! The draw for a view depends on the seed and the view's name only, not the level (common
//! random numbers: the levels differ in scale only). An existing file is reused only when
//! it records ([`DetectedFrom`]) the same checkpoint folder and weights (SHA-256 of
//! `model.bpk`), the same dataset folder, manifest and COCO file (their SHA-256), input
//! scale and pose noise; a file that records none of it (written before the field) is
//! recomputed, not trusted. Delete a file to force a new pass anyway.
//!
//! Each dataset's clouds are normalised by the limits of its own world frame (its
//! `dataset.json`'s `world_frame`; the model's training limits for a dataset that records
//! none), as the training normalised them; positions come out in that dataset's world frame.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use motdetr_data::manifest::MANIFEST_FILE;
use motdetr_data::split::{mix_seed, stable_hash};
use motdetr_data::{Dataset, Split, ViewRecord};
use motdetr_geometry::PoseNoise;
pub use motdetr_model::Backend;
use motdetr_model::checkpoint::{WEIGHTS_FILE, read_checksums, sha256_hex};
use motdetr_model::input::InputNormalisation;
use motdetr_model::{LocatedDetection, NetworkKind, TrainedModel};

use crate::detections::DetectedFrom;
use crate::pipeline::ViewDetector;
use crate::{EvalError, EvalObserver, Input, Network, ViewDetection, ViewDetections};

/// The label of a model in the tables: the run folder's name.
pub fn label(run: &Path) -> String {
    run.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| run.display().to_string())
}

/// The label of a model run at `input_scale`: the run's label, with `-x<scale>` unless the
/// scale is 1, so that the rows and files of two scales differ.
pub fn scaled_label(run: &Path, input_scale: f64) -> String {
    if input_scale == 1.0 {
        label(run)
    } else {
        format!("{}-x{input_scale}", label(run))
    }
}

/// Camera-pose noise for a detection pass: the paper's level `t_noise` and the seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassNoise {
    pub t_noise: f64,
    pub seed: u64,
}

/// The file of a pass under `dir`: `<label>.json`, or
/// `<label>-pose-noise-<t>-seed-<s>.json` with noise.
pub fn detections_file(dir: &Path, label: &str, noise: Option<PassNoise>) -> PathBuf {
    dir.join(match noise {
        None => format!("{label}.json"),
        Some(n) => format!("{label}-pose-noise-{}-seed-{}.json", n.t_noise, n.seed),
    })
}

/// `input_scale` finite and in `(0, MAX_INPUT_SCALE]`, else an error naming the field.
fn check_input_scale(input_scale: f64) -> Result<(), EvalError> {
    motdetr_model::check_input_scale(input_scale).map_err(|_| EvalError::Option {
        field: "input_scale",
        message: format!(
            "{input_scale} is not a number in (0, {}]",
            motdetr_model::MAX_INPUT_SCALE
        ),
    })
}

/// The network's variant as a detections file records it.
fn input_of(model: &TrainedModel) -> Input {
    if model.is_3d() {
        Input::ThreeD
    } else {
        Input::TwoD
    }
}

/// The network as a detections file records it.
fn network_of(model: &TrainedModel) -> Network {
    match model.kind() {
        NetworkKind::MotDetr => Network::MotDetr,
        NetworkKind::FairMot => Network::FairMot,
    }
}

/// One view through `model` (input resized by `input_scale`, 1: native resolution), its
/// cloud normalised by `normalisation` (its dataset's, [`TrainedModel::normalisation_for`]),
/// with `noise` on the camera pose (seeded by the view's name; `None`: the recorded pose).
pub fn detect_view(
    model: &TrainedModel,
    view: &ViewRecord,
    normalisation: &InputNormalisation,
    noise: Option<PassNoise>,
    input_scale: f64,
) -> Result<Vec<ViewDetection>, EvalError> {
    let pose_noise = noise.map_or(PoseNoise::None, |n| PoseNoise::paper_experiment(n.t_noise));
    let key = mix_seed(noise.map_or(0, |n| n.seed), stable_hash(&view.name));
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(key);
    let found = model
        .detect_view_normalised(view, normalisation, &pose_noise, &mut rng, input_scale)
        .map_err(|source| EvalError::Model {
            at: format!("detecting in view `{}`", view.name),
            source,
        })?;
    Ok(found.into_iter().filter_map(to_view_detection).collect())
}

/// A box clipped to nothing by the sigmoid's limits cannot be scored or tracked: `None`.
fn to_view_detection(d: LocatedDetection) -> Option<ViewDetection> {
    let b = d.detection.bbox;
    (b.w > 0.0 && b.h > 0.0).then_some(ViewDetection {
        bbox: [b.x, b.y, b.w, b.h],
        score: d.detection.score,
        embedding: d.detection.embedding,
        position: d.position,
    })
}

/// Detects in every test view of `data` with the model in `run` (a run folder or a
/// checkpoint folder) on `backend`; writes (or reuses, see the module docs) the file
/// [`detections_file`] names under `dir` and returns its contents.
pub fn detect_test_views(
    run: &Path,
    data: &Path,
    dir: &Path,
    backend: Backend,
    noise: Option<PassNoise>,
    input_scale: f64,
    observer: &mut dyn EvalObserver,
) -> Result<ViewDetections, EvalError> {
    let model_error = |at: String| move |source| EvalError::Model { at, source };
    check_input_scale(input_scale)?;
    let label = scaled_label(run, input_scale);
    let file = detections_file(dir, &label, noise);
    let device = backend
        .device()
        .map_err(model_error(format!("backend {backend:?}")))?;
    let model = TrainedModel::load(run, device).map_err(model_error(format!(
        "loading the model of {}",
        run.display()
    )))?;
    let ds = Dataset::open(data)
        .map_err(|e| EvalError::data(format!("opening {}", data.display()), e))?;
    let from = detected_from(
        &model.checkpoint,
        data,
        &ds.manifest().annotations_file,
        noise,
        input_scale,
    )?;
    // An unreadable or invalid file is computed again, as a missing one.
    if let Ok(existing) = ViewDetections::read(&file)
        && reusable(&existing, &label, network_of(&model), &from)
    {
        observer.detected(&file, true);
        return Ok(existing);
    }
    let test: Vec<usize> = (0..ds.len())
        .filter(|&i| ds.split(i) == Split::Test)
        .collect();
    if test.is_empty() {
        return Err(EvalError::Dataset {
            dir: data.to_path_buf(),
            message: "no views in the `test` split".into(),
        });
    }
    observer.detecting(
        &match noise {
            None => label.clone(),
            Some(n) => format!("{label} (T_noise {})", n.t_noise),
        },
        test.len(),
    );
    let normalisation = model.normalisation_for(&ds);
    let mut views = BTreeMap::new();
    for &i in &test {
        let view = ds
            .view(i)
            .map_err(|e| EvalError::data(format!("view {}", ds.name(i)), e))?;
        let dets =
            detect_view(&model, &view, &normalisation, noise, input_scale).map_err(
                |e| match e {
                    EvalError::Model { at, source } => EvalError::Model {
                        at: format!("{}: {at}", data.display()),
                        source,
                    },
                    other => other,
                },
            )?;
        views.insert(ds.name(i), dets);
        observer.view_detected();
    }
    let set = ViewDetections {
        model: label,
        input: input_of(&model),
        network: network_of(&model),
        dataset: data.display().to_string(),
        views,
        detected_from: Some(from),
        source: Some(file.clone()),
    };
    set.write(&file)?;
    observer.detected(&file, false);
    Ok(set)
}

/// What a pass with the weights in `checkpoint` over the dataset `data` (its COCO file
/// `annotations_file`, relative to it) is computed from. The weights' digest is the one
/// `checksums.sha256` lists (loading the model has checked it against the file), else the
/// file's own; errors name the file that could not be read.
pub fn detected_from(
    checkpoint: &Path,
    data: &Path,
    annotations_file: &str,
    noise: Option<PassNoise>,
    input_scale: f64,
) -> Result<DetectedFrom, EvalError> {
    let canonical = |p: &Path| {
        std::fs::canonicalize(p)
            .map(|c| c.display().to_string())
            .map_err(|e| EvalError::io(p, e))
    };
    let file_sha256 = |p: &Path| {
        std::fs::read(p)
            .map(|bytes| sha256_hex(&bytes))
            .map_err(|e| EvalError::io(p, e))
    };
    let listed = read_checksums(checkpoint)
        .map_err(|source| EvalError::Model {
            at: format!("reading the checksums of {}", checkpoint.display()),
            source,
        })?
        .and_then(|entries| {
            entries
                .into_iter()
                .find_map(|(name, hex)| (name == WEIGHTS_FILE).then_some(hex))
        });
    let weights_sha256 = match listed {
        Some(hex) => hex,
        None => file_sha256(&checkpoint.join(WEIGHTS_FILE))?,
    };
    Ok(DetectedFrom {
        checkpoint: canonical(checkpoint)?,
        weights_sha256,
        dataset: canonical(data)?,
        manifest_sha256: file_sha256(&data.join(MANIFEST_FILE))?,
        annotations_sha256: file_sha256(&data.join(annotations_file))?,
        input_scale,
        pose_noise: noise.map(|n| (n.t_noise, n.seed)),
    })
}

/// `existing` is the pass that `label`'s `network` would compute from `from`: the same label
/// and network, and a recorded origin equal to `from` (a file that records none is not
/// trusted).
pub fn reusable(
    existing: &ViewDetections,
    label: &str,
    network: Network,
    from: &DetectedFrom,
) -> bool {
    existing.model == label
        && existing.network == network
        && existing.detected_from.as_ref() == Some(from)
}

/// [`detect_test_views`] for every run of `runs`, in order.
pub fn detect_all(
    runs: &[PathBuf],
    data: &Path,
    dir: &Path,
    backend: Backend,
    noise: Option<PassNoise>,
    input_scale: f64,
    observer: &mut dyn EvalObserver,
) -> Result<Vec<ViewDetections>, EvalError> {
    runs.iter()
        .map(|r| detect_test_views(r, data, dir, backend, noise, input_scale, observer))
        .collect()
}

/// The passes an evaluation of `runs` needs, added to `options`: the clean pass of every run
/// (appended to `options.detections`) and, with `through_network`, one pass per
/// `options.pose_noise` level from noisy camera poses (`options.noisy_detections`, seed
/// `options.seed`: Table 6 through the network). The options are checked before the noisy
/// passes, so a bad level costs no detection. Files go to `dir` ([`detections_file`]).
pub fn detect_passes(
    options: &mut crate::Options,
    runs: &[PathBuf],
    dir: &Path,
    backend: Backend,
    input_scale: f64,
    through_network: bool,
    observer: &mut dyn EvalObserver,
) -> Result<(), EvalError> {
    let data = options.data.clone();
    let clean = detect_all(runs, &data, dir, backend, None, input_scale, observer)?;
    options.detections.extend(clean);
    if through_network && !runs.is_empty() {
        options.check()?;
        for t_noise in options.pose_noise.clone() {
            let noise = PassNoise {
                t_noise,
                seed: options.seed,
            };
            let level = detect_all(
                runs,
                &data,
                dir,
                backend,
                Some(noise),
                input_scale,
                observer,
            )?;
            options.noisy_detections.push((t_noise, level));
        }
    }
    Ok(())
}

/// A trained MOT-DETR as the online [`crate::Pipeline`]'s detector: every view at the
/// recorded pose, its input resized by `input_scale` (1: native resolution), positions the
/// authors' mean of the box's central half, as [`detect_test_views`] writes them.
pub struct ModelDetector {
    pub model: TrainedModel,
    pub input_scale: f64,
    /// How the views' clouds are normalised: the model's default until
    /// [`Self::for_dataset`] sets the views' dataset's own.
    pub normalisation: InputNormalisation,
}

impl ModelDetector {
    /// Loads `run` (a run folder or a checkpoint folder) on `backend`.
    pub fn load(run: &Path, backend: Backend, input_scale: f64) -> Result<Self, EvalError> {
        let at = |what: String| move |source| EvalError::Model { at: what, source };
        check_input_scale(input_scale)?;
        let device = backend
            .device()
            .map_err(at(format!("backend {backend:?}")))?;
        let model = TrainedModel::load(run, device)
            .map_err(at(format!("loading the model of {}", run.display())))?;
        let normalisation = model.normalisation;
        Ok(Self {
            model,
            input_scale,
            normalisation,
        })
    }

    /// Normalises the views by the limits of `dataset`'s world frame (the dataset the
    /// pipeline's views come from).
    pub fn for_dataset(mut self, dataset: &Dataset) -> Self {
        self.normalisation = self.model.normalisation_for(dataset);
        self
    }
}

impl ViewDetector for ModelDetector {
    fn input(&self) -> Input {
        input_of(&self.model)
    }

    fn detect(&mut self, view: &ViewRecord) -> Result<Vec<ViewDetection>, EvalError> {
        detect_view(
            &self.model,
            view,
            &self.normalisation,
            None,
            self.input_scale,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkpoint folder holding only weights of `bytes` (the digest needs no network).
    fn checkpoint(dir: &Path, bytes: &[u8]) -> PathBuf {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join(WEIGHTS_FILE), bytes).unwrap();
        dir.to_path_buf()
    }

    /// A dataset folder holding only the two files the fingerprint reads.
    fn dataset(dir: &Path, coco: &str) -> PathBuf {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join(MANIFEST_FILE), "{\"name\": \"d\"}").unwrap();
        std::fs::write(dir.join("coco.json"), coco).unwrap();
        dir.to_path_buf()
    }

    fn pass(model: &str, from: Option<DetectedFrom>) -> ViewDetections {
        ViewDetections {
            model: model.into(),
            input: Input::ThreeD,
            network: Network::MotDetr,
            dataset: "data".into(),
            views: BTreeMap::new(),
            detected_from: from,
            source: None,
        }
    }

    /// `runs/a/best` and `runs/b/best` share the label `best`; a dataset regenerated in place
    /// keeps its path: neither may reuse the other's pass, and a file that records no origin
    /// is never trusted.
    #[test]
    fn a_pass_is_reused_only_for_the_same_weights_dataset_scale_and_noise() {
        let tmp = tempfile::tempdir().unwrap();
        let a = checkpoint(&tmp.path().join("runs/a/best"), b"weights a");
        let b = checkpoint(&tmp.path().join("runs/b/best"), b"weights a");
        let data = dataset(&tmp.path().join("data"), "{\"images\": []}");
        let from = |ckpt: &Path, noise, scale| {
            detected_from(ckpt, &data, "coco.json", noise, scale).unwrap()
        };
        let of_a = from(&a, None, 1.0);
        assert_eq!(label(&a), label(&b));
        assert_eq!(of_a.weights_sha256, sha256_hex(b"weights a"));
        assert_eq!(
            of_a,
            from(&a, None, 1.0),
            "the same inputs, the same origin"
        );
        let written = pass("best", Some(of_a.clone()));
        assert!(reusable(&written, "best", Network::MotDetr, &of_a));

        // Another checkpoint folder, even with equal bytes; other weights in the same folder.
        assert!(!reusable(
            &written,
            "best",
            Network::MotDetr,
            &from(&b, None, 1.0)
        ));
        std::fs::write(a.join(WEIGHTS_FILE), b"weights a, retrained").unwrap();
        let retrained = from(&a, None, 1.0);
        assert!(!reusable(&written, "best", Network::MotDetr, &retrained));
        // The digest `checksums.sha256` lists is the one recorded.
        let listed = "0123456789abcdef".repeat(4);
        std::fs::write(a.join("checksums.sha256"), format!("{listed}  model.bpk\n")).unwrap();
        assert_eq!(from(&a, None, 1.0).weights_sha256, listed);
        std::fs::remove_file(a.join("checksums.sha256")).unwrap();

        // The dataset regenerated at the same path; the same bytes at another path.
        std::fs::write(data.join("coco.json"), "{\"images\": [1]}").unwrap();
        assert!(!reusable(
            &written,
            "best",
            Network::MotDetr,
            &from(&a, None, 1.0)
        ));
        std::fs::write(data.join("coco.json"), "{\"images\": []}").unwrap();
        std::fs::write(a.join(WEIGHTS_FILE), b"weights a").unwrap();
        assert!(reusable(
            &written,
            "best",
            Network::MotDetr,
            &from(&a, None, 1.0)
        ));
        let moved = dataset(&tmp.path().join("data2"), "{\"images\": []}");
        let elsewhere = detected_from(&a, &moved, "coco.json", None, 1.0).unwrap();
        assert!(!reusable(&written, "best", Network::MotDetr, &elsewhere));

        // Scale and noise; another label or network; a file without an origin.
        let noise = PassNoise {
            t_noise: 0.01,
            seed: 3,
        };
        for other in [from(&a, None, 0.5), from(&a, Some(noise), 1.0)] {
            assert!(!reusable(&written, "best", Network::MotDetr, &other));
        }
        assert!(!reusable(&written, "other", Network::MotDetr, &of_a));
        assert!(!reusable(&written, "best", Network::FairMot, &of_a));
        assert!(!reusable(
            &pass("best", None),
            "best",
            Network::MotDetr,
            &of_a
        ));

        // The origin survives the file; a missing input is an error naming it.
        let file = tmp.path().join("out/best.json");
        written.write(&file).unwrap();
        assert_eq!(
            ViewDetections::read(&file).unwrap().detected_from,
            Some(of_a)
        );
        let e = detected_from(&a, &data, "missing.json", None, 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.json"), "{e}");
    }
}

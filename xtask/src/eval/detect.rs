//! `cargo xtask eval --model RUN[,RUN...]`: runs each trained model once over every test
//! view of the dataset and writes its per-view detections file
//! (`OUT/detections/<label>.json`, see [`super::view_detections`]); the tracking and the
//! tables then read those files like any other detector's.
//!
//! Detection is per view, not per sequence, so one pass serves all experiments and
//! repetitions. With `--pose-noise`, each level gets its own pass
//! (`OUT/detections/<label>-pose-noise-<t>-seed-<s>.json`): every view's camera pose is
//! perturbed by the paper's 6-DoF Gaussian before the cloud is built, so the network sees the
//! noisy XYZ image and the 3D positions come from the noisy cloud, as in the paper's Table 6.
//! The draw for a view depends on the seed and the view's name only, not the level (common
//! random numbers: the levels differ in scale only). An existing file for the same model
//! checkpoint and dataset is reused (delete it to force a new pass).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use motdetr_data::split::{mix_seed, stable_hash};
use motdetr_data::{Dataset, Split};
use motdetr_geometry::PoseNoise;
use motdetr_model::{Backend, TrainedModel};

use super::view_detections::{Input, ViewDetection, ViewDetections};

/// The label of a model in the tables: the run folder's name.
pub fn label(run: &Path) -> String {
    run.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| run.display().to_string())
}

/// The label of a model run at `input_scale` (`--input-scale`): the run's label, with
/// `-x<scale>` unless the scale is 1, so that the rows and files of two scales differ.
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

/// Detects in every test view of `data` with the model in `run`, its input resized by
/// `input_scale` (1: native resolution, [`TrainedModel::detect_view_scaled`]); writes (or
/// reuses) `out/detections/<label>.json` (or the pose-noise file, see the module docs) and
/// returns its contents.
pub fn detect_test_views(
    run: &Path,
    data: &Path,
    out: &Path,
    backend: Backend,
    noise: Option<PassNoise>,
    input_scale: f64,
) -> anyhow::Result<ViewDetections> {
    motdetr_model::check_input_scale(input_scale).context("--input-scale")?;
    let label = scaled_label(run, input_scale);
    let file_name = match noise {
        None => format!("{label}.json"),
        Some(n) => format!("{label}-pose-noise-{}-seed-{}.json", n.t_noise, n.seed),
    };
    let file = out.join("detections").join(file_name);
    let device = backend.device()?;
    let model = TrainedModel::load(run, device)
        .with_context(|| format!("loading the model of {}", run.display()))?;
    let stamp = format!("{}", model.checkpoint.display());
    if file.is_file() {
        if let Ok(existing) = ViewDetections::read(&file) {
            if existing.dataset == data.display().to_string() && existing.model == label {
                // Same label and dataset: reuse only if the checkpoint is older than the file.
                let newer = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
                if newer(&model.checkpoint.join("model.bpk")) <= newer(&file) {
                    eprintln!("reusing {} (from {stamp})", file.display());
                    return Ok(existing);
                }
            }
        }
    }
    let ds = Dataset::open(data).with_context(|| format!("opening {}", data.display()))?;
    let test: Vec<usize> = (0..ds.len())
        .filter(|&i| ds.split(i) == Split::Test)
        .collect();
    if test.is_empty() {
        anyhow::bail!("{}: no views in the `test` split", data.display());
    }
    let bar = ProgressBar::new(test.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} views ({per_sec}, eta {eta})",
        )
        .expect("valid template"),
    );
    bar.set_prefix(match noise {
        None => format!("detect {label}"),
        Some(n) => format!("detect {label} (T_noise {})", n.t_noise),
    });
    let pose_noise = noise.map_or(PoseNoise::None, |n| PoseNoise::paper_experiment(n.t_noise));
    let mut views = BTreeMap::new();
    for &i in &test {
        let view = ds
            .view(i)
            .with_context(|| format!("{}: view {}", data.display(), ds.name(i)))?;
        let key = mix_seed(noise.map_or(0, |n| n.seed), stable_hash(&ds.name(i)));
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(key);
        let found = model
            .detect_view_scaled(&view, &pose_noise, &mut rng, input_scale)
            .with_context(|| format!("{}: detecting in view `{}`", data.display(), view.name))?;
        let dets = found
            .into_iter()
            .map(|d| ViewDetection {
                bbox: [
                    d.detection.bbox.x,
                    d.detection.bbox.y,
                    d.detection.bbox.w,
                    d.detection.bbox.h,
                ],
                score: d.detection.score,
                embedding: d.detection.embedding,
                position: d.position,
            })
            // A box clipped to nothing by the sigmoid's limits cannot be scored or tracked.
            .filter(|d| d.bbox[2] > 0.0 && d.bbox[3] > 0.0)
            .collect();
        views.insert(ds.name(i), dets);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let set = ViewDetections {
        model: label,
        input: if model.is_3d() {
            Input::ThreeD
        } else {
            Input::TwoD
        },
        dataset: data.display().to_string(),
        views,
        source: Some(file.clone()),
    };
    set.write(&file)?;
    Ok(set)
}

/// The detection files of `runs` (in order).
pub fn detect_all(
    runs: &[PathBuf],
    data: &Path,
    out: &Path,
    backend: Backend,
    noise: Option<PassNoise>,
    input_scale: f64,
) -> anyhow::Result<Vec<ViewDetections>> {
    runs.iter()
        .map(|r| detect_test_views(r, data, out, backend, noise, input_scale))
        .collect()
}

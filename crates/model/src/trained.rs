//! A trained model ready for inference: weights, configuration and the input
//! normalisation it was trained with, loaded from a run folder or a checkpoint folder.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use motdetr_data::ViewRecord;
use motdetr_geometry::{BoxXywh, PoseNoise, PositionReducer, detection_position};
use rand::Rng;

use crate::checkpoint::load_network;
use crate::config::InputKind;
use crate::error::ModelError;
use crate::fit::{BEST_FILE, RUN_FILE, RunSpec};
use crate::inference::{Detection, Detector, ImageView};
use crate::input::augment::resize;
use crate::input::{InputNormalisation, NetworkInput, Sample};
use crate::network::{NetworkConfig, NetworkKind};
use crate::train::Trainer;

/// A detection with its 3D position (world frame, metres; `None` when the central half of
/// the box has no valid point, or for a view without depth).
#[derive(Debug, Clone, PartialEq)]
pub struct LocatedDetection {
    pub detection: Detection,
    pub position: Option<[f64; 3]>,
}

#[derive(Debug)]
pub struct TrainedModel {
    pub detector: Detector,
    /// Either network's config (which network: [`Self::kind`]).
    pub config: NetworkConfig,
    /// The normalisation of a dataset that records no world frame (the run's `--limits`);
    /// a dataset that records one is normalised by its own limits
    /// ([`Self::normalisation_for`]), as in training.
    pub normalisation: InputNormalisation,
    /// The checkpoint folder the weights came from.
    pub checkpoint: PathBuf,
}

impl TrainedModel {
    /// Loads `path`: a run folder (its `best/` checkpoint, else `last/`) or a checkpoint
    /// folder (`model.bpk` + `config.json`). The normalisation comes from the checkpoint's
    /// `best.json`, else the run's `run.json`.
    pub fn load(path: &Path, device: Device) -> Result<Self, ModelError> {
        // `best.old` / `last.old` when a save was killed between its two renames: the
        // previous best is still the best, not `last/`.
        let best = Trainer::checkpoint_dir(&path.join("best"));
        let last = Trainer::checkpoint_dir(&path.join("last"));
        let checkpoint = if best.join("model.bpk").is_file() {
            best
        } else if last.join("model.bpk").is_file() {
            last
        } else {
            path.to_path_buf()
        };
        if !checkpoint.join("model.bpk").is_file() {
            return Err(ModelError::Weights {
                path: path.to_path_buf(),
                message: "neither a run folder (best/ or last/) nor a checkpoint folder \
                          (model.bpk + config.json)"
                    .into(),
            });
        }
        let normalisation = read_normalisation(&checkpoint)?;
        let (model, config) = load_network(&checkpoint, &device)?;
        Ok(Self {
            detector: Detector::of_network(model, &config, device),
            config,
            normalisation,
            checkpoint,
        })
    }

    pub fn is_3d(&self) -> bool {
        self.config.input() == InputKind::RgbXyz
    }

    /// Which network this is (a detections file records it).
    pub fn kind(&self) -> NetworkKind {
        self.config.kind()
    }

    /// How `dataset`'s views are normalised for this model: by the limits of the dataset's
    /// own world frame, or, for a dataset written before datasets recorded one, by the
    /// model's [`Self::normalisation`] (what it was trained with for such data).
    pub fn normalisation_for(&self, dataset: &motdetr_data::Dataset) -> InputNormalisation {
        InputNormalisation::of_dataset(dataset, self.normalisation).0
    }

    /// Detects in one dataset view at its native resolution, with 3D positions from the
    /// view's cloud (moved by `pose_noise`, as a wrong robot pose would move it).
    pub fn detect_view<R: Rng + ?Sized>(
        &self,
        view: &ViewRecord,
        pose_noise: &PoseNoise,
        rng: &mut R,
    ) -> Result<Vec<LocatedDetection>, ModelError> {
        self.detect_view_scaled(view, pose_noise, rng, 1.0)
    }

    /// [`Self::detect_view`] with the network's input resized by `input_scale` (RGB
    /// bilinear, XYZ nearest-neighbour, as the training's multi-scale batches): the boxes
    /// come back in the view's own pixels and the 3D positions from its full-resolution
    /// cloud. Above 1 small fruit cover more backbone tokens (a test-time zoom; the
    /// training's random crops already showed the network fruit at up to ~2.5 x their
    /// native size), for data whose resolution differs from the training's; on this
    /// project's tiny-3d every scale but 1 lowered HOTA (docs/FINDINGS.md, "A test-time input
    /// scale").
    /// `input_scale` must be finite and in (0, 4].
    pub fn detect_view_scaled<R: Rng + ?Sized>(
        &self,
        view: &ViewRecord,
        pose_noise: &PoseNoise,
        rng: &mut R,
        input_scale: f64,
    ) -> Result<Vec<LocatedDetection>, ModelError> {
        self.detect_view_normalised(view, &self.normalisation, pose_noise, rng, input_scale)
    }

    /// [`Self::detect_view_scaled`] with the view's cloud normalised by `normalisation` (that
    /// of the view's dataset, [`Self::normalisation_for`]) instead of the model's default.
    pub fn detect_view_normalised<R: Rng + ?Sized>(
        &self,
        view: &ViewRecord,
        normalisation: &InputNormalisation,
        pose_noise: &PoseNoise,
        rng: &mut R,
        input_scale: f64,
    ) -> Result<Vec<LocatedDetection>, ModelError> {
        check_input_scale(input_scale)?;
        let NetworkInput {
            width: w,
            height: h,
            rgb,
            xyz,
            cloud_world,
        } = NetworkInput::from_view(view, normalisation, self.is_3d(), pose_noise, rng)?;
        let native = Sample {
            width: w,
            height: h,
            rgb,
            xyz,
            boxes: Vec::new(),
            ids: Vec::new(),
        };
        let input = if input_scale == 1.0 {
            native
        } else {
            let sw = ((w as f64 * input_scale).round() as usize).max(1);
            let sh = ((h as f64 * input_scale).round() as usize).max(1);
            resize(&native, sw, sh)
        };
        let (nw, nh) = (input.width, input.height);
        let found = self.detector.detect(
            ImageView::new(nw, nh, &input.rgb),
            input.xyz.as_deref().map(|x| ImageView::new(nw, nh, x)),
        )?;
        // Back to the view's pixels (per axis: the rounding of the sizes differs a little).
        let (fx, fy) = (w as f64 / nw as f64, h as f64 / nh as f64);
        Ok(found
            .into_iter()
            .map(|mut d| {
                let b = d.bbox;
                d.bbox = BoxXywh::new(b.x * fx, b.y * fy, b.w * fx, b.h * fy);
                LocatedDetection {
                    position: cloud_world
                        .as_ref()
                        .and_then(|c| detection_position(c, d.bbox, PositionReducer::Mean)),
                    detection: d,
                }
            })
            .collect())
    }
}

/// Largest test-time input scale: at 4 a 960 x 540 view already makes 32,400 stride-16
/// tokens, and the encoder's attention matrices grow with their square.
pub const MAX_INPUT_SCALE: f64 = 4.0;

/// `input_scale` of [`TrainedModel::detect_view_scaled`]: finite, in `(0, MAX_INPUT_SCALE]`.
pub fn check_input_scale(input_scale: f64) -> Result<(), ModelError> {
    if input_scale.is_finite() && input_scale > 0.0 && input_scale <= MAX_INPUT_SCALE {
        Ok(())
    } else {
        Err(ModelError::Config {
            field: "input_scale",
            message: format!("{input_scale} is not a number in (0, {MAX_INPUT_SCALE}]"),
        })
    }
}

fn read_normalisation(checkpoint: &Path) -> Result<InputNormalisation, ModelError> {
    #[derive(serde::Deserialize)]
    struct Best {
        normalisation: InputNormalisation,
    }
    let best = checkpoint.join(BEST_FILE);
    if best.is_file() {
        let text = std::fs::read_to_string(&best).map_err(|source| ModelError::Io {
            path: best.clone(),
            source,
        })?;
        let b: Best = serde_json::from_str(&text).map_err(|source| ModelError::Json {
            path: best.clone(),
            source,
        })?;
        return Ok(b.normalisation);
    }
    let run = checkpoint.parent().map(|p| p.join(RUN_FILE));
    match run {
        Some(run) if run.is_file() => {
            let text = std::fs::read_to_string(&run).map_err(|source| ModelError::Io {
                path: run.clone(),
                source,
            })?;
            let spec: RunSpec = serde_json::from_str(&text).map_err(|source| ModelError::Json {
                path: run.clone(),
                source,
            })?;
            Ok(spec.normalisation)
        }
        _ => Err(ModelError::Input {
            what: checkpoint.display().to_string(),
            message: format!(
                "no {BEST_FILE} here and no {RUN_FILE} in the parent folder: \
                              the XYZ normalisation of this model is unknown"
            ),
        }),
    }
}

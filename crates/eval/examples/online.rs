//! The online pipeline on a generated sequence: one synthetic tomato plant, 24 random views,
//! each view through `Pipeline::process` (detector -> per-view rules -> MOT-DETR's tracker),
//! then the tracks and the 3D map printed.
//!
//! ```text
//! cargo run --release -p motdetr-eval --example online [-- CHECKPOINT_DIR]
//! ```
//! Without an argument the detector is the oracle (the ground truth as detections, so
//! every track is right); with a checkpoint folder (e.g. `assets/tiny-3d`, needs the
//! default `model` feature) the trained network detects, at the checkpoint's resolution.

use motdetr_data::Dataset;
use motdetr_data::sequences::{Experiment, SequenceOptions, build_sequences};
use motdetr_eval::{
    EvalError, Input, Pipeline, Positions, Preparation, ViewDetector, detector_fn,
    oracle_detections,
};
use motdetr_geometry::Intrinsics;
use motdetr_synth::DropRule;
use motdetr_synth::dataset::{CameraMode, GenerateConfig, generate};
use motdetr_track::{MotDetrConfig, MotDetrTracker};
use std::collections::BTreeMap;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let checkpoint = std::env::args().nth(1);
    let dir = tempfile::tempdir()?;
    let data = dir.path().join("plant");
    let (width, height) = (480, 270);
    let mut cfg = GenerateConfig::new(1, 24, 7);
    cfg.camera = CameraMode::Random;
    cfg.intrinsics = Intrinsics::realsense_l515_960x540().scaled(0.5, 0.5)?;
    cfg.drop_rule = DropRule::for_image(width, height);
    cfg.test_plants = 1;
    cfg.val_fraction = 0.0;
    cfg.pcd = false;
    generate(&data, &cfg, &|_, _| {})?;
    let dataset = Dataset::open(&data)?;

    // The sequence the batch evaluation would draw: Synthetic-Random, one repetition.
    let reps = build_sequences(
        &dataset,
        &SequenceOptions {
            experiment: Experiment::SyntheticRandom,
            reps: 1,
            len: 24,
            seed: 7,
        },
    )?;
    let seq = &reps[0].sequences[0];

    let detector: Box<dyn ViewDetector> = match checkpoint {
        None => {
            let oracle = oracle_detections(&dataset, "oracle", Input::ThreeD)?;
            Box::new(detector_fn(Input::ThreeD, move |view| {
                Ok(oracle.view(&view.name)?.to_vec())
            }))
        }
        Some(run) => model_detector(&run, &dataset)?,
    };
    let tracker = Box::new(MotDetrTracker::new(MotDetrConfig::default())?);
    // Positions as the evaluation's `--positions median --centre-shift 1`: the median of
    // each box's central half, moved one box radius to the fruit's centre.
    let rules = Preparation {
        min_score: 0.0,
        box_refine: None,
        positions: Positions::Median,
    };
    let mut pipeline = Pipeline::new(detector, tracker).with_rules(rules, 1.0)?;

    let mut frames_seen: BTreeMap<u64, Vec<u32>> = BTreeMap::new();
    for &v in &seq.views {
        let view = dataset.view(v)?;
        let result = pipeline.process(&view)?;
        println!(
            "frame {:2} ({}): {} detections, tracks {:?}",
            result.frame,
            view.name,
            result.detections.len(),
            result.rows.iter().map(|r| r.id).collect::<Vec<_>>()
        );
        for r in &result.rows {
            frames_seen.entry(r.id).or_default().push(r.frame);
        }
    }
    println!("\n{} tracks:", frames_seen.len());
    for (id, frames) in &frames_seen {
        println!(
            "  track {id}: seen in {} frames, first {}",
            frames.len(),
            frames[0]
        );
    }
    let map = pipeline.map();
    println!("\nmap ({} objects, world metres):", map.objects.len());
    for o in &map.objects {
        let Some(p) = o.position else { continue };
        println!(
            "  {}: [{:+.3}, {:+.3}, {:+.3}], {} detections",
            o.id, p[0], p[1], p[2], o.hits
        );
    }
    Ok(())
}

#[cfg(feature = "model")]
fn model_detector(run: &str, dataset: &Dataset) -> Result<Box<dyn ViewDetector>, EvalError> {
    let d = motdetr_eval::detect::ModelDetector::load(
        std::path::Path::new(run),
        motdetr_eval::detect::Backend::Flex,
        1.0,
    )?
    .for_dataset(dataset);
    Ok(Box::new(d))
}

#[cfg(not(feature = "model"))]
fn model_detector(_run: &str, _dataset: &Dataset) -> Result<Box<dyn ViewDetector>, EvalError> {
    Err(EvalError::Option {
        field: "checkpoint",
        message: format!("{_run}: needs the `model` feature (build without --no-default-features)"),
    })
}

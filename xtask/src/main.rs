//! `cargo xtask <command>`: the runner that composes the MOT-DETR crates.
//!
//! Each command lives in its own module with a `clap::Args` struct and a `run`
//! function. Errors go to stderr and exit with code 2.

use clap::{Parser, Subcommand};

#[cfg(feature = "model")]
mod bench_model;
mod bench_render;
mod cocoeval;
#[cfg(feature = "model")]
mod demo;
mod embedding_check;
mod eval;
mod generate;
mod gpu_check;
mod gt_detections;
mod import;
mod locate;
mod metrics;
#[cfg(feature = "model")]
mod overfit_check;
#[cfg(feature = "model")]
mod params;
mod rerun;
mod sequences;
mod track;
#[cfg(feature = "model")]
mod train;

#[derive(Parser)]
#[command(
    name = "xtask",
    about = "MOT-DETR in Rust: data, training, tracking, evaluation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// HOTA / CLEAR MOT / Identity of a tracker against MOTChallenge ground truth.
    Metrics(metrics::Args),
    /// COCO bbox evaluation (pycocotools' 12 numbers) of a detections list.
    Cocoeval(cocoeval::Args),
    /// Generate synthetic tomato plants and render RGB-D views in the real data's format.
    Generate(generate::Args),
    /// Time the synthetic renderer against Open3D's RaycastingScene on the same scene.
    BenchRender(bench_render::Args),
    /// Import the authors' real-data folder (COCO with seq / track_id, PCD with VIEWPOINT).
    Import(import::Args),
    /// Build Real-Sort / Real-Random / Synthetic-Random sequences from a dataset.
    Sequences(sequences::Args),
    /// Run a tracker on a JSON Lines detections file.
    Track(track::Args),
    /// The paper's tracking experiments and pose-noise study from per-view detections.
    Eval(eval::Args),
    /// A detections file made from a dataset's ground truth (the oracle detector).
    GtDetections(gt_detections::Args),
    /// A detections file's 3D positions recomputed from the dataset's depth (mean or median).
    Locate(locate::Args),
    /// How well a detections file's embeddings separate identities, per cosine gate.
    EmbeddingCheck(embedding_check::Args),
    /// Parameter counts of a model preset (CNN / transformer / total).
    #[cfg(feature = "model")]
    Params(params::Args),
    /// The whole system on the shipped checkpoint: one synthetic plant, 100 views, tracked
    /// and scored, with overlays and the 3D map (a few minutes on a CPU).
    #[cfg(feature = "model")]
    Demo(demo::Args),
    /// Train MOT-DETR on datasets in the synthetic/real format (resumable).
    #[cfg(feature = "model")]
    Train(train::Args),
    /// CPU time of the paper-size networks: forward and one training step.
    #[cfg(feature = "model")]
    BenchModel(bench_model::Args),
    /// The GPU check: flex-vs-GPU agreement, paper FPS at 960x540, the paper-3d training step
    /// (builds the wgpu backend in its own profile; exits 3 without a GPU).
    GpuCheck(gpu_check::Args),
    /// The overfitting check: tiny-3d memorises 8 synthetic views; when mAP@0.5 reached the
    /// target.
    #[cfg(feature = "model")]
    OverfitCheck(overfit_check::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Metrics(a) => metrics::run(a),
        Command::Cocoeval(a) => cocoeval::run(a),
        Command::Generate(a) => generate::run(a),
        Command::BenchRender(a) => bench_render::run(a),
        Command::Import(a) => import::run(a),
        Command::Sequences(a) => sequences::run(a),
        Command::Track(a) => track::run(a),
        Command::Eval(a) => eval::run(a),
        Command::GtDetections(a) => gt_detections::run(a),
        Command::Locate(a) => locate::run(a),
        Command::EmbeddingCheck(a) => embedding_check::run(a),
        #[cfg(feature = "model")]
        Command::Params(a) => params::run(a),
        #[cfg(feature = "model")]
        Command::BenchModel(a) => bench_model::run(a),
        Command::GpuCheck(a) => gpu_check::run(a),
        #[cfg(feature = "model")]
        Command::Train(a) => train::run(a),
        #[cfg(feature = "model")]
        Command::Demo(a) => demo::run(a),
        #[cfg(feature = "model")]
        Command::OverfitCheck(a) => overfit_check::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {}", error_text(&e));
        std::process::exit(2);
    }
}

/// Refuses a non-empty `--out` for a new dataset unless `--overwrite` is given (`generate`,
/// `import`): checked before the library's own refusal, which names its option, not the flag.
/// Both replace only an earlier dataset, with `--overwrite`; the library refuses any other
/// folder then (`motdetr_data::replace::checked_out`).
fn refuse_non_empty_dataset_out(out: &std::path::Path, overwrite: bool) -> anyhow::Result<()> {
    if !overwrite && std::fs::read_dir(out).is_ok_and(|mut entries| entries.next().is_some()) {
        anyhow::bail!(
            "--out {} exists and is not empty: pass --overwrite to replace it when it is an \
             earlier dataset (it holds {}; any other folder is refused), or choose another \
             --out",
            out.display(),
            motdetr_data::MANIFEST_FILE
        );
    }
    Ok(())
}

/// An output-folder refusal (`motdetr_eval::out_folder`) in the command line's words
/// (`--out`, `--overwrite`): `program` names whose output it is, `overwrite` what
/// `--overwrite` would do.
fn out_folder_error(
    e: motdetr_eval::out_folder::OutFolderError,
    out: &std::path::Path,
    program: &str,
    overwrite: &str,
) -> anyhow::Error {
    use motdetr_eval::out_folder::OutFolderError as E;
    let out = out.display();
    match e {
        E::NoName { .. } => anyhow::anyhow!("--out {out}: not a folder {program} can replace"),
        E::NotAFolder { .. } => {
            anyhow::anyhow!("--out {out} exists and is not a folder: choose another --out")
        }
        E::NotOurs { marker, .. } => anyhow::anyhow!(
            "--out {out} is not empty and is not an earlier {program} output (it has no \
             {marker} file): nothing was written or removed; choose another --out, an empty \
             or missing folder, or pass --overwrite to {overwrite}"
        ),
        E::Foreign { path, marker } => anyhow::anyhow!(
            "{} exists and holds no {marker} file, so it is not an earlier {program} output: \
             {program} builds its output there; move it away or choose another --out",
            path.display()
        ),
        e => e.into(),
    }
}

/// The flag of a library setting field named like it (`train.lr` -> `--lr`,
/// `ply.sphere_radius` -> `--sphere-radius`): the last segment, `_` written `-`.
fn field_flag(field: &str) -> String {
    let name = field.rsplit('.').next().unwrap_or(field);
    format!("--{}", name.replace('_', "-"))
}

/// The error and its causes joined by ": ", each said once. Many library errors already
/// end with their cause's text (`"{path}: {source}"`), so anyhow's `{:#}`, which appends
/// every cause, printed those twice (`bad.txt:1: ... "abc": bad.txt:1: ... "abc"`).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if text.ends_with(&c) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&c);
    }
    text
}

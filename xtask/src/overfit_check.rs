//! `cargo xtask overfit-check`: the model's overfitting check in one command.
//!
//! ```text
//! cargo xtask overfit-check --out DIR [--minutes 10] [--target 0.9] [--seed 0]
//! ```
//!
//! Generates the 8 views of `docs/RECIPE.md` ("The overfitting check") into `DIR/data`
//! (kept and reused when it is already there), trains `tiny-3d` on them with the documented
//! flags into `DIR/run` through `cargo xtask train`'s own code, and prints when validation
//! mAP@0.5 on the same views first reached the target, in iterations and wall seconds of
//! training (`motdetr_model::fit::RunLog::validations`: steps and validations, not start-up).
//! `--json` prints the same as one object. A target that is not reached is reported as
//! missed (exit status 0: it is a measurement, not a test).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Parser;
use motdetr_model::fit::{RunLog, Validation};

#[derive(clap::Args)]
pub struct Args {
    /// Folder for the data (`DIR/data`) and the run (`DIR/run`, must not exist yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Training time in minutes.
    #[arg(long, default_value_t = 10.0)]
    pub minutes: f64,
    /// mAP@0.5 to reach on the 8 training views.
    #[arg(long, default_value_t = 0.9)]
    pub target: f64,
    /// Model seed (the data is always generated with seed 5).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Stop after this many iterations even if time is left (for quick checks of the command;
    /// validation runs every 10 iterations, at the end of each epoch).
    #[arg(long)]
    pub stop_after: Option<usize>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Parses an argument list with a subcommand's own `clap::Args`, so this command runs
/// `generate` and `train` exactly as their command lines would.
#[derive(Parser)]
struct Generate {
    #[command(flatten)]
    args: crate::generate::Args,
}

#[derive(Parser)]
struct Train {
    #[command(flatten)]
    args: crate::train::Args,
}

/// A fixed command line's words (paths are pushed separately: they may hold spaces).
fn words(line: &str) -> Vec<String> {
    line.split_whitespace().map(str::to_string).collect()
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.minutes > 0.0 && args.minutes.is_finite()) {
        bail!("--minutes {} must be a positive number", args.minutes);
    }
    if !(0.0..=1.0).contains(&args.target) {
        bail!("--target {} is not in [0, 1]", args.target);
    }
    let data = args.out.join("data");
    let run_dir = args.out.join("run");
    if run_dir.exists() {
        bail!(
            "{} exists: remove it for a new check (its time would not be comparable), or \
             continue it with `cargo xtask train --out {} --resume`",
            run_dir.display(),
            run_dir.display()
        );
    }
    if !data.join("dataset.json").exists() {
        let mut argv = words("generate --out");
        argv.push(data.display().to_string());
        argv.extend(words(
            "--plants 1 --views 8 --seed 5 --camera random --width 480 --height 270 \
             --test-plants 0 --val-fraction 0 --no-pcd",
        ));
        let g = Generate::try_parse_from(argv).context("overfit-check: generate arguments")?;
        crate::generate::run(g.args)?;
    }
    // The documented check (docs/RECIPE.md, "The overfitting check").
    let mut argv = words("train --real");
    argv.push(data.display().to_string());
    argv.push("--out".into());
    argv.push(run_dir.display().to_string());
    argv.extend(words(
        "--preset tiny-3d --real-repeat 5 --no-augment --sizes 270x480 --queries 30 --lr 1e-3 \
         --backbone-lr-factor 1 --aux-loss --background-weight 0.1 --dropout 0 \
         --output-stride 16 --epochs 1000 --batch-size 4 --validate-on-train \
         --checkpoint-every 0 --query-source selected-with-content --box-size-init 0.05",
    ));
    argv.extend([
        "--seed".to_string(),
        args.seed.to_string(),
        "--max-minutes".into(),
        args.minutes.to_string(),
    ]);
    if let Some(n) = args.stop_after {
        argv.extend(["--stop-after".to_string(), n.to_string()]);
    }
    let t = Train::try_parse_from(argv).context("overfit-check: train arguments")?;
    crate::train::run(t.args)?;

    let reach = RunLog::read(&run_dir)?.target_reach(args.target);
    let (first, best, last) = (reach.first_at_target, reach.best, reach.last);
    if args.json {
        let mut out = serde_json::to_value(reach)?;
        out["run"] = serde_json::json!(run_dir);
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!("\n| | iteration | training seconds | mAP@0.5 |\n|---|---:|---:|---:|");
    let row = |name: &str, v: Option<Validation>| match v {
        Some(v) => println!(
            "| {name} | {} | {:.0} | {:.3} |",
            v.iteration, v.seconds, v.map50
        ),
        None => println!("| {name} | - | - | - |"),
    };
    row(&format!("first >= {}", args.target), first);
    row("best", best);
    row("last", last);
    match first {
        Some(v) => println!(
            "\ntarget mAP@0.5 >= {} met at iteration {} after {:.1} min of training",
            args.target,
            v.iteration,
            v.seconds / 60.0
        ),
        None => println!(
            "\ntarget mAP@0.5 >= {} MISSED in {} min (best {:.3})",
            args.target,
            args.minutes,
            best.map_or(0.0, |b| b.map50)
        ),
    }
    Ok(())
}

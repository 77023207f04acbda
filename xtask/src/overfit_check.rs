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
//! training (the `seconds` column of `epochs.csv`: steps and validations, not start-up).
//! `--json` prints the same as one object. A target that is not reached is reported as
//! missed (exit status 0: it is a measurement, not a test).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Parser;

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

/// One validation row of `epochs.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Validation {
    pub iteration: usize,
    /// Training wall seconds up to and including this validation.
    pub seconds: f64,
    pub map50: f64,
}

/// Reads `iteration`, `seconds` (summed) and `val_map50` from a run's `epochs.csv`.
pub fn read_validations(path: &Path) -> anyhow::Result<Vec<Validation>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .with_context(|| format!("{}: empty file", path.display()))?
        .split(',')
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .with_context(|| format!("{}: no column `{name}`", path.display()))
    };
    let (it, sec, map) = (col("iteration")?, col("seconds")?, col("val_map50")?);
    let mut total = 0.0;
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let field = |c: usize, name: &str| {
            fields
                .get(c)
                .with_context(|| format!("{} line {}: no `{name}`", path.display(), i + 2))
        };
        let parse = |c: usize, name: &str| -> anyhow::Result<f64> {
            let v = field(c, name)?;
            v.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .with_context(|| format!("{} line {}: `{name}` = {v:?}", path.display(), i + 2))
        };
        total += parse(sec, "seconds")?;
        let iteration = field(it, "iteration")?.parse::<usize>().with_context(|| {
            format!(
                "{} line {}: `iteration` is not a count",
                path.display(),
                i + 2
            )
        })?;
        // Epochs without validation leave the column empty.
        if field(map, "val_map50")?.is_empty() {
            continue;
        }
        out.push(Validation {
            iteration,
            seconds: total,
            map50: parse(map, "val_map50")?,
        });
    }
    Ok(out)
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

    let vals = read_validations(&run_dir.join("epochs.csv"))?;
    let first = vals.iter().find(|v| v.map50 >= args.target).copied();
    let best = vals
        .iter()
        .copied()
        .max_by(|a, b| a.map50.total_cmp(&b.map50));
    let last = vals.last().copied();
    if args.json {
        let v = |v: Option<Validation>| {
            v.map(|v| {
                serde_json::json!({"iteration": v.iteration, "seconds": v.seconds, "map50": v.map50})
            })
        };
        let out = serde_json::json!({
            "target": args.target,
            "met": first.is_some(),
            "first_at_target": v(first),
            "best": v(best),
            "last": v(last),
            "run": run_dir,
        });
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validations_sum_the_seconds_and_skip_epochs_without_validation() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("epochs.csv");
        std::fs::write(
            &p,
            "epoch,iteration,seconds,total,det,ce,l1,giou,id,val_map50,objectness\n\
             0,10,8.0,1,1,1,1,1,1,0.1,0\n\
             1,20,7.0,1,1,1,1,1,1,,0\n\
             2,30,9.5,1,1,1,1,1,1,0.95,0\n",
        )
        .unwrap();
        let v = read_validations(&p).unwrap();
        assert_eq!(
            v,
            vec![
                Validation {
                    iteration: 10,
                    seconds: 8.0,
                    map50: 0.1
                },
                Validation {
                    iteration: 30,
                    seconds: 24.5,
                    map50: 0.95
                },
            ]
        );
        std::fs::write(&p, "epoch,iteration,seconds,val_map50\n0,10,NaN,0.1\n").unwrap();
        let err = read_validations(&p).unwrap_err().to_string();
        assert!(err.contains("line 2") && err.contains("seconds"), "{err}");
        std::fs::write(&p, "epoch,iteration,val_map50\n").unwrap();
        let err = read_validations(&p).unwrap_err().to_string();
        assert!(err.contains("no column `seconds`"), "{err}");
    }
}

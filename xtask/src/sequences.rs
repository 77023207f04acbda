//! `cargo xtask sequences`: Real-Sort / Real-Random / Synthetic-Random sequences of a
//! dataset's test views, written as MOTChallenge ground truth in TrackEval's layout.
//!
//! ```text
//! cargo xtask sequences --data DATA --experiment real-sort --reps 5 --len 100 --seed 0 --out OUT
//! ```
//! writes `OUT/real-sort-r<k>/{gt/<seq>/gt/gt.txt, gt/<seq>/seqinfo.ini, seqmaps/real-sort-r<k>.txt,
//! sequences.json}` for k = 1..=reps and `OUT/real-sort.json`. What each experiment draws is
//! documented in `motdetr_data::sequences`.

use anyhow::Context;
use motdetr_data::sequences::{SequenceOptions, build_sequences, taken_outputs, write_sequences};
use motdetr_data::{Dataset, Experiment};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (with `dataset.json`).
    #[arg(long)]
    pub data: PathBuf,
    /// real-sort, real-random or synthetic-random.
    #[arg(long, value_parser = parse_experiment)]
    pub experiment: Experiment,
    /// Repetitions (independent random draws); the paper uses 5.
    #[arg(long, default_value_t = 5)]
    pub reps: usize,
    /// Views per sequence; the paper uses 100.
    #[arg(long, default_value_t = 100)]
    pub len: usize,
    /// Seed of the draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder: one benchmark folder per repetition plus `<experiment>.json`; other
    /// files in it are left alone, and an earlier output of the same names is replaced
    /// only with --overwrite.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the sequences and index of an earlier run in --out: each benchmark folder's
    /// gt/ is swapped for the new one whole (no earlier sequence stays), its seqmap and
    /// sequences.json rewritten; a folder or file of those names that the command did not
    /// write is refused, and other files in a benchmark folder are left alone.
    #[arg(long)]
    pub overwrite: bool,
}

fn parse_experiment(s: &str) -> Result<Experiment, String> {
    s.parse()
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let dataset = Dataset::open(&args.data)
        .with_context(|| format!("opening dataset {}", args.data.display()))?;
    let options = SequenceOptions {
        experiment: args.experiment,
        reps: args.reps,
        len: args.len,
        seed: args.seed,
    };
    // The options' own checks, said in the flags' words.
    let reps = build_sequences(&dataset, &options).map_err(|e| match e {
        motdetr_data::DataError::Invalid { field, message, .. }
            if field == "reps" || field == "len" =>
        {
            anyhow::anyhow!("--{field} {message}")
        }
        e => e.into(),
    })?;
    // Before anything is written: the names this run writes must be free, or --overwrite.
    let mut taken = taken_outputs(&args.out, &reps, args.experiment);
    if !taken.is_empty() && !args.overwrite {
        taken.truncate(3);
        anyhow::bail!(
            "--out {} already holds {} of an earlier run: nothing was written; pass \
             --overwrite to replace them, or choose another --out",
            args.out.display(),
            taken.join(", ")
        );
    }
    for rep in reps.iter().take(1) {
        for s in &rep.sequences {
            if s.views.len() < args.len {
                eprintln!(
                    "warning: pool `{}` has only {} views; its sequences are shorter than --len {}",
                    s.pool,
                    s.views.len(),
                    args.len
                );
            }
        }
    }
    let benches = write_sequences(&dataset, &reps, &options, &args.out)?;
    let n_seq: usize = reps.iter().map(|r| r.sequences.len()).sum();
    eprintln!(
        "{}: {} repetitions, {} sequences in total, written to {}",
        args.experiment,
        benches.len(),
        n_seq,
        args.out.display()
    );
    for b in &benches {
        println!("{}", b.display());
    }
    Ok(())
}

//! Generates the benchmark dataset and times our evaluation on it, without
//! criterion, so that the Python peers can be timed on the very same files.
//!
//! ```text
//! cargo run --release -p motdetr-metrics --example mot_bench -- generate DIR [--sequences 50] [--frames 1000] [--objects 40] [--seed 2024] [--fp-rate 0.3]
//! cargo run --release -p motdetr-metrics --example mot_bench -- eval DIR [--repeat 5] [--json OUT.json]
//! ```
//!
//! `eval` times the full evaluation (reading every file, all metrics of every
//! sequence, combining) `--repeat` times and prints one JSON line with the
//! timings; `--json` also writes the combined metrics in the `xtask metrics`
//! format. Thread count: `RAYON_NUM_THREADS` (default: all cores).

use std::path::PathBuf;
use std::time::Instant;

use motdetr_metrics::benchmark::{DatasetConfig, write_dataset};
use motdetr_metrics::layout;

fn usage() -> ! {
    eprintln!(
        "usage: mot_bench generate DIR [--sequences N] [--frames N] [--objects N] [--seed S] [--fp-rate R]"
    );
    eprintln!("       mot_bench eval DIR [--repeat N] [--json OUT]");
    std::process::exit(2);
}

/// `--name value` pairs after the positional arguments (hand-parsed: two
/// commands with a few numbers do not justify a CLI dependency for an example).
fn flag(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .map(|i| args.get(i + 1).cloned().unwrap_or_else(|| usage()))
}

fn num<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    flag(args, name).map_or(default, |v| v.parse().unwrap_or_else(|_| usage()))
}

/// CPU seconds (user + system, all threads) used by this process so far, from
/// `/proc/self/stat` (Linux; clock ticks of 1/100 s). `None` elsewhere.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        usage();
    }
    let dir = PathBuf::from(&args[1]);
    match args[0].as_str() {
        "generate" => {
            let d = DatasetConfig::default();
            let config = DatasetConfig {
                sequences: num(&args, "--sequences", d.sequences),
                frames: num(&args, "--frames", d.frames),
                objects: num(&args, "--objects", d.objects),
                seed: num(&args, "--seed", d.seed),
                fp_tracks_per_frame: num(&args, "--fp-rate", d.fp_tracks_per_frame),
                ..d
            };
            let t0 = Instant::now();
            let ds = write_dataset(&dir, &config).unwrap_or_else(|e| {
                eprintln!("error: {e}");
                std::process::exit(2)
            });
            eprintln!(
                "wrote {} sequences x {} frames x {} objects to {} in {:.2} s",
                ds.sequence_names.len(),
                config.frames,
                config.objects,
                dir.display(),
                t0.elapsed().as_secs_f64()
            );
        }
        "eval" => {
            let repeat: usize = num(&args, "--repeat", 5);
            let mut times = Vec::with_capacity(repeat);
            let mut cpu_times = Vec::with_capacity(repeat);
            let mut last = None;
            for _ in 0..repeat.max(1) {
                let c0 = cpu_seconds();
                let t0 = Instant::now();
                let e = layout::evaluate_paths(&dir.join("gt"), &dir.join("tracker"), None)
                    .unwrap_or_else(|e| {
                        eprintln!("error: {e}");
                        std::process::exit(2)
                    });
                times.push(t0.elapsed().as_secs_f64());
                if let (Some(a), Some(b)) = (c0, cpu_seconds()) {
                    cpu_times.push(b - a);
                }
                last = Some(e);
            }
            let e = last.expect("at least one run");
            if let Some(out) = flag(&args, "--json") {
                let text = serde_json::to_string_pretty(&e.to_json()).expect("serialisable");
                std::fs::write(&out, text).unwrap_or_else(|err| {
                    eprintln!("error: {out}: {err}");
                    std::process::exit(2)
                });
            }
            let mut sorted = times.clone();
            sorted.sort_by(f64::total_cmp);
            let threads = rayon::current_num_threads();
            println!(
                "{}",
                serde_json::json!({
                    "tool": "motdetr-metrics",
                    "threads": threads,
                    "sequences": e.sequences.len(),
                    "times_s": times,
                    "cpu_times_s": cpu_times,
                    "best_s": sorted[0],
                    "median_s": sorted[sorted.len() / 2],
                    "HOTA": e.combined.metrics()["HOTA"],
                })
            );
        }
        _ => usage(),
    }
}

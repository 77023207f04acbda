//! The paper's comparison on simulated sequences: every tracker, the same seeds.
//!
//! `cargo run --release -p motdetr-track --example compare_trackers [-- SEEDS [--normalisation-only]]`
//!
//! Prints HOTA / AssA / IDSW (IDSW summed over seeds; HOTA family combined the
//! TrackEval way) per tracker and scenario, including the hybrid cost with the
//! authors' matrix-max normalisation against the fixed gate normalisation.

#[path = "../tests/sim/mod.rs"]
mod sim;

use motdetr_track::{
    HybridConfig, HybridTracker, JdeConfig, JdeTracker, MotDetrConfig, MotDetrTracker,
    Position3dConfig, Position3dTracker, PositionNormalisation, SortConfig, SortTracker, Tracker,
};
use sim::{SimConfig, simulate};

/// Builds a fresh tracker (one per sequence).
type MakeTracker = Box<dyn Fn() -> Box<dyn Tracker>>;

fn trackers() -> Vec<(&'static str, MakeTracker)> {
    let hybrid = |w: f64, n: PositionNormalisation| {
        move || -> Box<dyn Tracker> {
            Box::new(
                HybridTracker::new(HybridConfig {
                    weight: w,
                    normalisation: n,
                    ..HybridConfig::default()
                })
                .unwrap(),
            )
        }
    };
    vec![
        (
            "motdetr",
            Box::new(|| {
                Box::new(MotDetrTracker::new(MotDetrConfig::default()).unwrap()) as Box<dyn Tracker>
            }),
        ),
        (
            "hybrid w=0.5 max",
            Box::new(hybrid(0.5, PositionNormalisation::MatrixMax)),
        ),
        (
            "hybrid w=0.5 gate",
            Box::new(hybrid(0.5, PositionNormalisation::Gate)),
        ),
        (
            "hybrid w=0.8 max",
            Box::new(hybrid(0.8, PositionNormalisation::MatrixMax)),
        ),
        (
            "hybrid w=0.8 gate",
            Box::new(hybrid(0.8, PositionNormalisation::Gate)),
        ),
        (
            "position3d",
            Box::new(|| {
                Box::new(Position3dTracker::new(Position3dConfig::default()).unwrap())
                    as Box<dyn Tracker>
            }),
        ),
        (
            "position3d R=1e-4",
            Box::new(|| {
                Box::new(
                    Position3dTracker::new(Position3dConfig {
                        filter: motdetr_track::PositionFilterParams {
                            initial_variance: 1e-4,
                            measurement_variance: 1e-4,
                            process_variance: 1e-6,
                        },
                        ..Position3dConfig::default()
                    })
                    .unwrap(),
                ) as Box<dyn Tracker>
            }),
        ),
        (
            "sort",
            Box::new(|| {
                Box::new(SortTracker::new(SortConfig::default()).unwrap()) as Box<dyn Tracker>
            }),
        ),
        (
            "jde",
            Box::new(|| {
                Box::new(JdeTracker::new(JdeConfig::default()).unwrap()) as Box<dyn Tracker>
            }),
        ),
        (
            "jde activate at birth",
            Box::new(|| {
                Box::new(
                    JdeTracker::new(JdeConfig {
                        activate_at_birth: true,
                        ..JdeConfig::default()
                    })
                    .unwrap(),
                ) as Box<dyn Tracker>
            }),
        ),
    ]
}

/// HOTA, AssA, IDSW of one tracker over seeds (HOTA family combined over seeds).
fn combined(seqs: &[sim::SimSequence], make: &dyn Fn() -> Box<dyn Tracker>) -> (f64, f64, f64) {
    let results: Vec<_> = seqs
        .iter()
        .map(|seq| {
            let mut t = make();
            let rows = sim::run(t.as_mut(), seq);
            motdetr_metrics::evaluate_sequence(&seq.gt_rows, &rows, Some(seq.frames.len())).unwrap()
        })
        .collect();
    let m = motdetr_metrics::combine(&results).metrics();
    (m["HOTA"], m["AssA"], m["IDSW"])
}

/// The hybrid cost's two normalisations on the same sequences.
fn normalisation_sweep(seeds: u64) {
    println!(
        "\nHybrid normalisation, w = 0.5, random viewpoints, {seeds} seeds per row (2000 + seed):\n"
    );
    println!("| emb noise | pos noise | HOTA max | HOTA gate | IDSW max | IDSW gate |");
    println!("|---|---|---|---|---|---|");
    let (mut wins, mut rows) = (0, 0);
    for emb in [1.5, 2.0, 2.5] {
        for pos in [0.005, 0.01, 0.02] {
            let cfg = SimConfig {
                embedding_noise: emb,
                position_noise: pos,
                ..SimConfig::default()
            };
            let seqs: Vec<_> = (0..seeds).map(|s| simulate(&cfg, 2000 + s)).collect();
            let run = |n: PositionNormalisation| {
                combined(&seqs, &|| {
                    Box::new(
                        HybridTracker::new(HybridConfig {
                            normalisation: n,
                            ..HybridConfig::default()
                        })
                        .unwrap(),
                    ) as Box<dyn Tracker>
                })
            };
            let (hm, _, im) = run(PositionNormalisation::MatrixMax);
            let (hg, _, ig) = run(PositionNormalisation::Gate);
            rows += 1;
            if hg >= hm {
                wins += 1;
            }
            println!(
                "| {emb} | {:.0} mm | {hm:.4} | {hg:.4} | {im} | {ig} |",
                pos * 1000.0
            );
        }
    }
    println!("\ngate normalisation >= matrix max in {wins} of {rows} rows");
}

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    if std::env::args().any(|a| a == "--normalisation-only") {
        normalisation_sweep(seeds);
        return;
    }
    let scenarios: Vec<(&str, SimConfig)> = vec![
        ("random, clean", SimConfig::default()),
        (
            "random, emb noise 2.0, pos 1 cm",
            SimConfig {
                embedding_noise: 2.0,
                position_noise: 0.01,
                ..SimConfig::default()
            },
        ),
        (
            "random, emb noise 3.0, pos 2 cm",
            SimConfig {
                embedding_noise: 3.0,
                position_noise: 0.02,
                ..SimConfig::default()
            },
        ),
        (
            "random, emb noise 3.0, pos 5 cm",
            SimConfig {
                embedding_noise: 3.0,
                position_noise: 0.05,
                ..SimConfig::default()
            },
        ),
        (
            "sorted, emb noise 3.0, pos 2 cm, box 2 px",
            SimConfig {
                embedding_noise: 3.0,
                position_noise: 0.02,
                box_noise: 2.0,
                sorted: true,
                ..SimConfig::default()
            },
        ),
    ];
    println!(
        "{seeds} seeds per scenario, 100 frames, 25 tomatoes; HOTA/AssA combined over seeds, IDSW summed\n"
    );
    println!("| scenario | tracker | HOTA | AssA | IDSW |");
    println!("|---|---|---|---|---|");
    for (name, cfg) in &scenarios {
        let seqs: Vec<_> = (0..seeds).map(|s| simulate(cfg, 1000 + s)).collect();
        for (tname, make) in trackers() {
            let (hota, ass_a, idsw) = combined(&seqs, make.as_ref());
            println!("| {name} | {tname} | {hota:.4} | {ass_a:.4} | {idsw} |");
        }
    }
    normalisation_sweep(2 * seeds);
}

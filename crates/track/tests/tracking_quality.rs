//! Tracking quality on simulated sequences, scored with the TrackEval-exact
//! metrics of `motdetr-metrics`.

mod sim;

use motdetr_track::{
    HybridConfig, HybridTracker, JdeConfig, JdeTracker, MotDetrConfig, MotDetrTracker,
    Position3dConfig, Position3dTracker, PositionFilterParams, PositionNormalisation, SortConfig,
    SortTracker, Tracker,
};
use sim::{SimConfig, score, simulate};

fn motdetr() -> MotDetrTracker {
    MotDetrTracker::new(MotDetrConfig::default()).unwrap()
}

/// HOTA of a fresh tracker per seed, averaged.
fn mean_hota(config: &SimConfig, seeds: &[u64], make: &dyn Fn() -> Box<dyn Tracker>) -> f64 {
    seeds
        .iter()
        .map(|&s| {
            let seq = simulate(config, s);
            let mut t = make();
            score(&seq, &sim::run(t.as_mut(), &seq)).hota
        })
        .sum::<f64>()
        / seeds.len() as f64
}

#[test]
fn motdetr_scores_hota_099_on_random_viewpoints_with_true_boxes() {
    // Ground-truth boxes, positions with 5 mm noise, embeddings = identity + noise.
    let config = SimConfig::default();
    for seed in [1, 2, 3] {
        let seq = simulate(&config, seed);
        let detections: usize = seq.frames.iter().map(|f| f.detections.len()).sum();
        assert!(
            detections > 500,
            "the scene shows enough tomatoes ({detections})"
        );
        let mut t = motdetr();
        let s = score(&seq, &sim::run(&mut t, &seq));
        assert!(
            s.hota >= 0.99,
            "seed {seed}: HOTA {} (AssA {}, IDSW {})",
            s.hota,
            s.ass_a,
            s.idsw
        );
        // Every tomato that was ever seen is one track, no more.
        let seen: std::collections::BTreeSet<usize> = seq
            .frames
            .iter()
            .flat_map(|f| f.truth.iter().copied())
            .collect();
        assert_eq!(t.tracks().len(), seen.len(), "seed {seed}");
    }
}

#[test]
fn motdetr_degrades_gracefully_with_embedding_noise() {
    let seeds = [11, 12, 13, 14];
    let levels = [0.5, 1.5, 2.0, 2.5, 3.0];
    let hotas: Vec<f64> = levels
        .iter()
        .map(|&noise| {
            let config = SimConfig {
                embedding_noise: noise,
                ..SimConfig::default()
            };
            mean_hota(&config, &seeds, &|| Box::new(motdetr()))
        })
        .collect();
    eprintln!("embedding noise {levels:?} -> mean HOTA {hotas:?}");
    for w in hotas.windows(2) {
        assert!(
            w[1] <= w[0] + 0.01,
            "HOTA should not rise with noise: {hotas:?}"
        );
    }
    assert!(hotas[0] > 0.95, "{hotas:?}");
    assert!(
        hotas[0] - hotas[hotas.len() - 1] > 0.3,
        "noise must matter: {hotas:?}"
    );
    // Graceful: no cliff between neighbouring levels larger than the whole range's half.
    for w in hotas.windows(2) {
        assert!(
            w[0] - w[1] < 0.5 * (hotas[0] - hotas[hotas.len() - 1]) + 0.05,
            "{hotas:?}"
        );
    }
}

#[test]
fn hybrid_with_either_normalisation_is_exact_on_clean_data() {
    let config = SimConfig::default();
    for normalisation in [
        PositionNormalisation::MatrixMax,
        PositionNormalisation::Gate,
    ] {
        for weight in [0.0, 0.5, 1.0] {
            let hota = mean_hota(&config, &[5, 6], &|| {
                Box::new(
                    HybridTracker::new(HybridConfig {
                        weight,
                        normalisation,
                        ..HybridConfig::default()
                    })
                    .unwrap(),
                )
            });
            assert!(hota >= 0.99, "{normalisation:?}, w = {weight}: HOTA {hota}");
        }
    }
}

#[test]
fn hybrid_uses_position_when_appearance_is_ambiguous() {
    // Noisy embeddings, good positions: adding the position term must help.
    let config = SimConfig {
        embedding_noise: 2.0,
        position_noise: 0.01,
        ..SimConfig::default()
    };
    let seeds = [21, 22, 23];
    let appearance = mean_hota(&config, &seeds, &|| Box::new(motdetr()));
    let hybrid = mean_hota(&config, &seeds, &|| {
        Box::new(
            HybridTracker::new(HybridConfig {
                normalisation: PositionNormalisation::Gate,
                ..HybridConfig::default()
            })
            .unwrap(),
        )
    });
    assert!(
        hybrid > appearance,
        "hybrid {hybrid} vs appearance only {appearance}"
    );
}

#[test]
fn position3d_with_tight_filter_is_exact_and_reference_filter_is_not() {
    let config = SimConfig::default();
    let tight = mean_hota(&config, &[7, 8], &|| {
        Box::new(
            Position3dTracker::new(Position3dConfig {
                filter: PositionFilterParams {
                    initial_variance: 1e-4,
                    measurement_variance: 1e-4,
                    process_variance: 1e-6,
                },
                ..Position3dConfig::default()
            })
            .unwrap(),
        )
    });
    assert!(tight >= 0.99, "{tight}");
    // The reference R = 0.01 m^2 gates at ~0.4 m: a tomato seen for the first time
    // is within the gate of a neighbour's track, and the assignment takes it.
    let reference = mean_hota(&config, &[7, 8], &|| {
        Box::new(Position3dTracker::new(Position3dConfig::default()).unwrap())
    });
    assert!(reference < tight, "{reference} vs {tight}");
}

#[test]
fn sort_follows_sorted_sequences_and_loses_random_ones() {
    let sorted = SimConfig {
        sorted: true,
        box_noise: 1.0,
        ..SimConfig::default()
    };
    let random = SimConfig {
        box_noise: 1.0,
        ..SimConfig::default()
    };
    let make = || Box::new(SortTracker::new(SortConfig::default()).unwrap()) as Box<dyn Tracker>;
    let on_sorted = mean_hota(&sorted, &[31, 32], &make);
    let on_random = mean_hota(&random, &[31, 32], &make);
    assert!(
        on_sorted > on_random + 0.1,
        "sorted {on_sorted}, random {on_random}"
    );
}

#[test]
fn jde_follows_sorted_sequences_and_loses_random_ones() {
    // FairMOT's pattern in the paper (strong on Real-Sort, weak on Real-Random):
    // between random viewpoints the box motion gate forbids the embedding match.
    let sorted = SimConfig {
        sorted: true,
        box_noise: 1.0,
        ..SimConfig::default()
    };
    let random = SimConfig {
        box_noise: 1.0,
        ..SimConfig::default()
    };
    let make = || Box::new(JdeTracker::new(JdeConfig::default()).unwrap()) as Box<dyn Tracker>;
    let on_sorted = mean_hota(&sorted, &[31, 32], &make);
    let on_random = mean_hota(&random, &[31, 32], &make);
    eprintln!("jde: sorted {on_sorted}, random {on_random}");
    assert!(
        on_sorted > on_random + 0.1,
        "sorted {on_sorted}, random {on_random}"
    );
}

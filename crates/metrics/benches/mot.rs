//! Full tracking evaluation (read files + HOTA/CLEAR/Identity/Count of every
//! sequence + combine) on the seeded benchmark dataset: 50 sequences x 1000
//! frames x 40 objects in TrackEval's layout, written to a temp folder.
//!
//! `cargo bench -p motdetr-metrics --bench mot`. The comparison with TrackEval
//! and motrics on the same files is `benches/peers/compare.sh` (see the
//! crate README).

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use motdetr_metrics::benchmark::{DatasetConfig, generate_sequence, write_dataset};
use motdetr_metrics::{layout, mot};

fn full_evaluation(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let config = DatasetConfig::default();
    let ds = write_dataset(dir.path(), &config).expect("dataset written");

    let mut group = c.benchmark_group("mot");
    // One full evaluation takes 1-4 s on 2 cores: 10 samples need ~40 s.
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(40));
    group.bench_function("50seq_x_1000fr_x_40obj_files_to_combined", |b| {
        b.iter(|| layout::evaluate_paths(&ds.gt_root, &ds.tracker_root, None).expect("evaluates"))
    });
    // One sequence in memory: the metrics alone, without parsing.
    let (gt, tr) = generate_sequence(&config, 0);
    group.measurement_time(Duration::from_secs(5));
    group.bench_function("1seq_in_memory_all_metrics", |b| {
        b.iter(|| mot::evaluate_sequence(&gt, &tr, Some(config.frames)).expect("evaluates"))
    });
    group.finish();
}

criterion_group!(benches, full_evaluation);
criterion_main!(benches);

//! Association speed, and the assignment solver against SciPy.
//!
//! * `association_step/*`: one `Tracker::step` with 500 live tracks and 40 new
//!   detections, 128-D embeddings (target: < 1 ms). `motdetr` is the realistic
//!   case (each detection a noisy view of one track; the 0.8 cosine gate leaves
//!   few candidates), `motdetr_ungated` sets the gate to 2 so every pair is
//!   admissible and the solver gets the full 500 x 40 problem (worst case).
//! * `lsap/*`: `motdetr_geometry::linear_sum_assignment` on uniform random
//!   matrices (200 x 200, 500 x 40). The matrices are written to
//!   `$TRACK_BENCH_OUT/matrices.json` (default: the system temp folder) with the
//!   optimal costs, so `benches/peers/compare.py` can time SciPy's
//!   `linear_sum_assignment` on exactly the same input; `benches/peers/run.sh`
//!   runs both and prints the table.
//!
//! Times are thread CPU time (see [`ThreadCpuTime`]), on both sides.

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use motdetr_geometry::{BoxXywh, linear_sum_assignment};
use motdetr_track::nalgebra::Vector3;
use motdetr_track::{
    Detection, HybridConfig, HybridTracker, MotDetrConfig, MotDetrTracker, Position3dConfig,
    Position3dTracker, PositionNormalisation, Tracker,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::hint::black_box;
use std::time::Duration;

/// Criterion measurement in CPU time of the benchmarking thread.
///
/// This machine is shared (several builds at once on 2 cores): wall-clock time
/// then measures the scheduler. Thread CPU time measures what the code costs,
/// and the SciPy peer is timed the same way (`time.thread_time`).
struct ThreadCpuTime;

static WALL: WallTime = WallTime;

fn thread_cpu_now() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "CLOCK_THREAD_CPUTIME_ID is available on Linux");
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

impl Measurement for ThreadCpuTime {
    type Intermediate = Duration;
    type Value = Duration;
    fn start(&self) -> Duration {
        thread_cpu_now()
    }
    fn end(&self, start: Duration) -> Duration {
        thread_cpu_now().saturating_sub(start)
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

type Crit = Criterion<ThreadCpuTime>;

const TRACKS: usize = 500;
const DETECTIONS: usize = 40;
const DIM: usize = 128;

/// 500 objects on a 3D grid (5 cm apart) with random identities; frame 1 sees
/// them all (creating 500 tracks), frame 2 sees 40 of them with noise.
fn scene(rng: &mut ChaCha8Rng) -> (Vec<Detection>, Vec<Detection>) {
    let identities: Vec<Vec<f32>> = (0..TRACKS)
        .map(|_| {
            (0..DIM)
                .map(|_| rng.sample::<f32, _>(StandardNormal))
                .collect()
        })
        .collect();
    let position = |k: usize| {
        Vector3::new(
            0.05 * (k % 8) as f64,
            0.05 * ((k / 8) % 8) as f64,
            0.05 * (k / 64) as f64,
        )
    };
    let boxed = |k: usize| BoxXywh::new((k % 30) as f64 * 30.0, (k / 30) as f64 * 30.0, 25.0, 25.0);
    let first: Vec<Detection> = (0..TRACKS)
        .map(|k| {
            Detection::boxed(boxed(k), 0.9)
                .with_embedding(identities[k].clone())
                .with_position(position(k))
        })
        .collect();
    let mut chosen: Vec<usize> = Vec::new();
    while chosen.len() < DETECTIONS {
        let k = rng.random_range(0..TRACKS);
        if !chosen.contains(&k) {
            chosen.push(k);
        }
    }
    let second = chosen
        .iter()
        .map(|&k| {
            let e: Vec<f32> = identities[k]
                .iter()
                .map(|&v| v + 0.5 * rng.sample::<f32, _>(StandardNormal))
                .collect();
            let p =
                position(k) + Vector3::from_fn(|_, _| 0.005 * rng.sample::<f64, _>(StandardNormal));
            Detection::boxed(boxed(k), 0.9)
                .with_embedding(e)
                .with_position(p)
        })
        .collect();
    (first, second)
}

fn bench_step<T: Tracker + Clone>(c: &mut Crit, name: &str, mut tracker: T) {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (first, second) = scene(&mut rng);
    tracker.step(1, &first).unwrap();
    assert_eq!(tracker.tracks().len(), TRACKS);
    // Sanity: in the realistic case every detection finds its own track.
    let mut probe = tracker.clone();
    let matched = probe
        .step(2, &second)
        .unwrap()
        .assignments
        .iter()
        .filter(|a| !a.unwrap().new_track)
        .count();
    eprintln!("{name}: {matched} of {DETECTIONS} detections matched an existing track");
    c.bench_function(&format!("association_step/{name}"), |b| {
        b.iter_batched(
            || tracker.clone(),
            |mut t| black_box(t.step(2, black_box(&second)).unwrap()),
            // One fresh clone right before each step, so the tracks are as hot in
            // cache as in a running tracker (a batch of clones would not be).
            BatchSize::PerIteration,
        )
    });
}

fn association(c: &mut Crit) {
    bench_step(
        c,
        "motdetr",
        MotDetrTracker::new(MotDetrConfig::default()).unwrap(),
    );
    bench_step(
        c,
        "motdetr_ungated",
        MotDetrTracker::new(MotDetrConfig {
            cosine_gate: 2.0,
            ..MotDetrConfig::default()
        })
        .unwrap(),
    );
    bench_step(
        c,
        "hybrid_gate_norm",
        HybridTracker::new(HybridConfig {
            normalisation: PositionNormalisation::Gate,
            ..HybridConfig::default()
        })
        .unwrap(),
    );
    bench_step(
        c,
        "position3d",
        Position3dTracker::new(Position3dConfig::default()).unwrap(),
    );
}

fn random_matrix(rows: usize, cols: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..rows * cols).map(|_| rng.random::<f64>()).collect()
}

fn lsap(c: &mut Crit) {
    let shapes = [(200usize, 200usize, 1u64), (500, 40, 2)];
    let mut entries = serde_json::Map::new();
    for &(rows, cols, seed) in &shapes {
        let m = random_matrix(rows, cols, seed);
        let pairs = linear_sum_assignment(&m, rows, cols, false).unwrap();
        let total: f64 = pairs.iter().map(|&(r, c)| m[r * cols + c]).sum();
        entries.insert(
            format!("{rows}x{cols}"),
            serde_json::json!({"rows": rows, "cols": cols, "optimal_cost": total, "data": m}),
        );
        c.bench_function(&format!("lsap/{rows}x{cols}"), |b| {
            b.iter(|| black_box(linear_sum_assignment(black_box(&m), rows, cols, false).unwrap()))
        });
    }
    let dir = std::env::var_os("TRACK_BENCH_OUT")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("motdetr-track-bench"));
    std::fs::create_dir_all(&dir).expect("bench output folder");
    let path = dir.join("matrices.json");
    std::fs::write(&path, serde_json::Value::Object(entries).to_string()).expect("write matrices");
    eprintln!("matrices written to {}", path.display());
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .with_measurement(ThreadCpuTime)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = association, lsap
}
criterion_main!(benches);

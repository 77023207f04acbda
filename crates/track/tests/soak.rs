//! Long runs: the trackers' memory must be bounded by the number of objects, not
//! by the number of frames (no per-frame history).

mod sim;

use motdetr_geometry::BoxXywh;
use motdetr_track::nalgebra::Vector3;
use motdetr_track::{
    Detection, HybridConfig, HybridTracker, JdeConfig, JdeTracker, MotDetrConfig, MotDetrTracker,
    Position3dConfig, Position3dTracker, PositionFilterParams, PositionNormalisation, SortConfig,
    SortTracker, Tracker,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const OBJECTS: usize = 20;
const MAX_PER_FRAME: usize = 8;

fn trackers() -> Vec<Box<dyn Tracker>> {
    vec![
        Box::new(MotDetrTracker::new(MotDetrConfig::default()).unwrap()),
        Box::new(
            HybridTracker::new(HybridConfig {
                normalisation: PositionNormalisation::Gate,
                ..HybridConfig::default()
            })
            .unwrap(),
        ),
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
        ),
        Box::new(SortTracker::new(SortConfig::default()).unwrap()),
        Box::new(JdeTracker::new(JdeConfig::default()).unwrap()),
    ]
}

/// Steps every tracker through `frames` frames of 0..=8 random objects out of 20
/// (an empty frame now and then), checking the footprint as it goes.
fn soak(frames: u32, dim: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let identities = sim::identity_vectors(OBJECTS, dim, &mut rng);
    let centres: Vec<Vector3<f64>> = (0..OBJECTS)
        .map(|k| Vector3::new(0.1 * (k % 5) as f64, 0.1 * (k / 5) as f64, 1.0))
        .collect();
    let mut trackers = trackers();
    let mut warm: Vec<usize> = vec![0; trackers.len()];
    let mut detections: Vec<Detection> = Vec::with_capacity(MAX_PER_FRAME);
    for frame in 1..=frames {
        detections.clear();
        let n = rng.random_range(0..=MAX_PER_FRAME);
        let mut chosen = [false; OBJECTS];
        while detections.len() < n {
            let k = rng.random_range(0..OBJECTS);
            if std::mem::replace(&mut chosen[k], true) {
                continue;
            }
            let embedding: Vec<f32> = identities[k]
                .iter()
                .map(|&e| e + 0.3 * rng.sample::<f32, _>(StandardNormal))
                .collect();
            let noise = Vector3::from_fn(|_, _| 0.003 * rng.sample::<f64, _>(StandardNormal));
            let bbox = BoxXywh::new(
                rng.random_range(0.0..900.0),
                rng.random_range(0.0..500.0),
                30.0,
                30.0,
            );
            detections.push(
                Detection::boxed(bbox, 0.9)
                    .with_embedding(embedding)
                    .with_position(centres[k] + noise),
            );
        }
        for (i, t) in trackers.iter_mut().enumerate() {
            t.step(frame, &detections).unwrap();
            let f = t.footprint();
            if t.name() == "sort" {
                // Random boxes: nearly every detection starts a track, and each
                // lives max_age + 1 frames.
                assert!(
                    f.tracks <= 4 * MAX_PER_FRAME,
                    "sort: {} tracks at frame {frame}",
                    f.tracks
                );
            } else if t.name() == "jde" {
                // Random boxes defeat the motion gate: detections start tracks,
                // unconfirmed ones go after one frame, lost ones after
                // max_time_lost + 1 = 31.
                assert!(
                    f.tracks <= 32 * MAX_PER_FRAME,
                    "jde: {} tracks at frame {frame}",
                    f.tracks
                );
            } else {
                assert!(
                    f.tracks <= OBJECTS,
                    "{}: {} tracks at frame {frame}",
                    t.name(),
                    f.tracks
                );
            }
            if t.name() == "jde" {
                // Its track count moves with the random lost tracks, and its
                // buffers (tracks x detections) with it, so they keep growing
                // slowly to the largest frame: check them against what the
                // largest possible frame needs (each Vec at most twice its length):
                // cost and solver matrices, four per-track and three
                // per-detection lists, the prepared embeddings.
                let (n, tracks) = (MAX_PER_FRAME, 33 * MAX_PER_FRAME);
                let bound = 2 * (2 * tracks * n + 4 * tracks + n * (dim + 5));
                assert!(
                    f.scratch_elements <= bound,
                    "jde: buffers at {} > {bound} at frame {frame}",
                    f.scratch_elements
                );
                continue;
            }
            if frame == frames / 10 {
                warm[i] = f.scratch_elements;
            }
            if frame > frames / 10 {
                assert!(
                    f.scratch_elements <= warm[i],
                    "{}: buffers grew from {} to {} at frame {frame}",
                    t.name(),
                    warm[i],
                    f.scratch_elements
                );
            }
        }
    }
    for t in &trackers {
        if t.name() != "sort" && t.name() != "jde" {
            assert_eq!(
                t.tracks().len(),
                OBJECTS,
                "{}: one track per object",
                t.name()
            );
            let hits: u64 = t.tracks().iter().map(|x| x.hits as u64).sum();
            assert!(hits > frames as u64 * 3, "{}", t.name());
        }
    }
}

/// 100,000 frames through all five trackers (about 5 s in release on this machine).
#[test]
fn soak_100k_frames_memory_bounded() {
    soak(100_000, 128);
}

//! A seeded synthetic MOTChallenge dataset for benchmarks and cross-checks.
//!
//! Writes TrackEval's folder layout (see [`crate::layout`]): `<root>/gt/<seq>/gt/gt.txt`,
//! `<root>/gt/<seq>/seqinfo.ini` and `<root>/tracker/<seq>.txt`. The ground truth
//! is a crowd of pedestrians-sized boxes walking across a 1920x1080 image,
//! entering and leaving; the tracker output is that ground truth degraded the way
//! real trackers are: box noise, missed stretches (occlusions), fresh ids after
//! long misses, spontaneous id switches, id swaps between neighbours and short
//! false-positive tracks. Same config and seed, same files, byte for byte.

use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};

use crate::error::MetricsError;
use crate::motchallenge::{MotRow, to_text, write_atomic};

/// Size and degradation of the generated dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetConfig {
    pub sequences: usize,
    pub frames: usize,
    /// Objects present at any time (each leaving object is replaced).
    pub objects: usize,
    pub seed: u64,
    /// Per-frame probability that a visible object starts a missed stretch.
    pub miss_start: f64,
    /// Mean length of a missed stretch, frames.
    pub miss_mean_len: f64,
    /// Per-frame probability of a spontaneous switch to a fresh tracker id.
    pub switch_rate: f64,
    /// Per-frame probability that an object swaps tracker ids with another.
    pub swap_rate: f64,
    /// Mean number of false-positive tracks started per frame.
    pub fp_tracks_per_frame: f64,
    /// Box noise, as a fraction of the box size (standard deviation).
    pub box_noise: f64,
}

impl Default for DatasetConfig {
    /// The benchmark's dataset: 50 sequences x 1000 frames x 40 objects.
    fn default() -> Self {
        Self {
            sequences: 50,
            frames: 1000,
            objects: 40,
            seed: 2024,
            miss_start: 0.01,
            miss_mean_len: 8.0,
            switch_rate: 0.001,
            swap_rate: 0.0005,
            fp_tracks_per_frame: 0.3,
            box_noise: 0.05,
        }
    }
}

const WIDTH: f64 = 1920.0;
const HEIGHT: f64 = 1080.0;

/// Paths of a generated dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub gt_root: PathBuf,
    pub tracker_root: PathBuf,
    pub sequence_names: Vec<String>,
}

/// Name of sequence `s`.
pub fn sequence_name(s: usize) -> String {
    format!("SYN-{s:03}")
}

/// Writes the dataset under `root` (created if needed; files are overwritten).
pub fn write_dataset(root: &Path, config: &DatasetConfig) -> Result<Dataset, MetricsError> {
    let gt_root = root.join("gt");
    let tracker_root = root.join("tracker");
    let mkdir = |p: &Path| {
        std::fs::create_dir_all(p).map_err(|source| MetricsError::Io {
            path: p.to_path_buf(),
            cause: source,
        })
    };
    mkdir(&tracker_root)?;
    let mut names = Vec::with_capacity(config.sequences);
    for s in 0..config.sequences {
        let name = sequence_name(s);
        let (gt, tracker) = generate_sequence(config, s);
        let seq_dir = gt_root.join(&name);
        mkdir(&seq_dir.join("gt"))?;
        write_atomic(&seq_dir.join("gt").join("gt.txt"), to_text(&gt).as_bytes())?;
        let ini = format!(
            "[Sequence]\nname={name}\nimDir=img1\nframeRate=30\nseqLength={}\nimWidth=1920\nimHeight=1080\nimExt=.jpg\n",
            config.frames
        );
        write_atomic(&seq_dir.join("seqinfo.ini"), ini.as_bytes())?;
        write_atomic(
            &tracker_root.join(format!("{name}.txt")),
            to_text(&tracker).as_bytes(),
        )?;
        names.push(name);
    }
    Ok(Dataset {
        gt_root,
        tracker_root,
        sequence_names: names,
    })
}

/// One walking object of the ground truth, and how the simulated tracker sees it.
struct Walker {
    gt_id: i64,
    x: f64,
    y: f64,
    w: f64,
    h: f64,
    vx: f64,
    vy: f64,
    frames_left: u32,
    tracker_id: i64,
    missed_left: u32,
}

/// Rounds to 2 decimals, as MOTChallenge files are written.
fn r2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// `(gt rows, tracker rows)` of sequence `s`, GT frame-major, tracker rows
/// shuffled within each frame (real trackers do not sort by GT).
pub fn generate_sequence(config: &DatasetConfig, s: usize) -> (Vec<MotRow>, Vec<MotRow>) {
    let mut rng =
        ChaCha8Rng::seed_from_u64(config.seed.wrapping_mul(1_000_003).wrapping_add(s as u64));
    let noise = Normal::new(0.0, 1.0).expect("unit normal");
    let fp_count = Poisson::new(config.fp_tracks_per_frame.max(1e-9)).expect("positive rate");
    let mut next_gt_id = 1000i64 + 17 * s as i64;
    let mut next_tracker_id = 1i64;
    let spawn = |rng: &mut ChaCha8Rng, next_gt: &mut i64, next_tr: &mut i64| {
        let h = rng.random_range(60.0..300.0);
        let w = h * rng.random_range(0.35..0.5);
        let walker = Walker {
            gt_id: *next_gt,
            x: rng.random_range(0.0..WIDTH - w),
            y: rng.random_range(0.0..HEIGHT - h),
            w,
            h,
            vx: rng.random_range(-4.0..4.0),
            vy: rng.random_range(-1.0..1.0),
            frames_left: rng.random_range(50..600),
            tracker_id: *next_tr,
            missed_left: 0,
        };
        *next_gt += 1;
        *next_tr += 1;
        walker
    };
    let mut walkers: Vec<Walker> = (0..config.objects)
        .map(|_| spawn(&mut rng, &mut next_gt_id, &mut next_tracker_id))
        .collect();
    // False-positive tracks: (tracker id, box, frames left).
    let mut fps: Vec<(i64, [f64; 4], u32)> = Vec::new();

    let mut gt_rows = Vec::with_capacity(config.frames * config.objects);
    let mut tr_rows = Vec::with_capacity(config.frames * config.objects);
    let mut frame_tr: Vec<MotRow> = Vec::new();
    for t in 1..=config.frames as u32 {
        frame_tr.clear();
        // Occasional id swap between two objects (crossing confusion).
        if walkers.len() >= 2 && rng.random::<f64>() < config.swap_rate * walkers.len() as f64 {
            let a = rng.random_range(0..walkers.len());
            let b = rng.random_range(0..walkers.len());
            if a != b {
                let ta = walkers[a].tracker_id;
                walkers[a].tracker_id = walkers[b].tracker_id;
                walkers[b].tracker_id = ta;
            }
        }
        for wk in walkers.iter_mut() {
            wk.x += wk.vx + 0.5 * noise.sample(&mut rng);
            wk.y += wk.vy + 0.3 * noise.sample(&mut rng);
            wk.w = (wk.w * (1.0 + 0.003 * noise.sample(&mut rng))).max(10.0);
            wk.h = (wk.h * (1.0 + 0.003 * noise.sample(&mut rng))).max(20.0);
            gt_rows.push(MotRow::new(
                t,
                wk.gt_id,
                r2(wk.x),
                r2(wk.y),
                r2(wk.w),
                r2(wk.h),
            ));

            if wk.missed_left == 0 && rng.random::<f64>() < config.miss_start {
                wk.missed_left = 1 + (rng.random::<f64>() * 2.0 * config.miss_mean_len) as u32;
            }
            if wk.missed_left > 0 {
                wk.missed_left -= 1;
                // Long occlusions often end with a new id.
                if wk.missed_left == 0 && rng.random::<f64>() < 0.5 {
                    wk.tracker_id = next_tracker_id;
                    next_tracker_id += 1;
                }
                continue;
            }
            if rng.random::<f64>() < config.switch_rate {
                wk.tracker_id = next_tracker_id;
                next_tracker_id += 1;
            }
            let sd = config.box_noise;
            let bw = (wk.w * (1.0 + sd * noise.sample(&mut rng))).max(2.0);
            let bh = (wk.h * (1.0 + sd * noise.sample(&mut rng))).max(2.0);
            let bx = wk.x + sd * wk.w * noise.sample(&mut rng);
            let by = wk.y + sd * wk.h * noise.sample(&mut rng);
            frame_tr.push(MotRow {
                conf: r2(rng.random_range(0.3..1.0)),
                ..MotRow::new(t, wk.tracker_id, r2(bx), r2(by), r2(bw), r2(bh))
            });
        }
        for _ in 0..fp_count.sample(&mut rng) as usize {
            let h = rng.random_range(40.0..250.0);
            let w = h * rng.random_range(0.3..0.6);
            let b = [
                rng.random_range(0.0..WIDTH - w),
                rng.random_range(0.0..HEIGHT - h),
                w,
                h,
            ];
            fps.push((next_tracker_id, b, rng.random_range(1..20)));
            next_tracker_id += 1;
        }
        for (id, b, left) in fps.iter_mut() {
            b[0] += 2.0 * noise.sample(&mut rng);
            b[1] += noise.sample(&mut rng);
            frame_tr.push(MotRow {
                conf: r2(rng.random_range(0.1..0.6)),
                ..MotRow::new(t, *id, r2(b[0]), r2(b[1]), r2(b[2]), r2(b[3]))
            });
            *left -= 1;
        }
        fps.retain(|f| f.2 > 0);
        // Fisher-Yates shuffle of the frame's tracker rows.
        for i in (1..frame_tr.len()).rev() {
            frame_tr.swap(i, rng.random_range(0..=i));
        }
        tr_rows.extend_from_slice(&frame_tr);

        // Objects that leave (end of life or out of the image) are replaced.
        for wk in walkers.iter_mut() {
            wk.frames_left = wk.frames_left.saturating_sub(1);
            let outside = wk.x + wk.w < 0.0 || wk.x > WIDTH || wk.y + wk.h < 0.0 || wk.y > HEIGHT;
            if wk.frames_left == 0 || outside {
                *wk = spawn(&mut rng, &mut next_gt_id, &mut next_tracker_id);
            }
        }
    }
    (gt_rows, tr_rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_and_realistic() {
        let config = DatasetConfig {
            sequences: 1,
            frames: 200,
            objects: 10,
            ..Default::default()
        };
        let (gt, tr) = generate_sequence(&config, 0);
        assert_eq!(generate_sequence(&config, 0), (gt.clone(), tr.clone()));
        assert_ne!(generate_sequence(&config, 1).0, gt);
        assert_eq!(gt.len(), 2000);
        let r = crate::mot::evaluate_sequence(&gt, &tr, Some(200)).unwrap();
        let m = r.metrics();
        assert!(m["MOTA"] > 0.6 && m["MOTA"] < 0.99, "MOTA {}", m["MOTA"]);
        assert!(m["HOTA"] > 0.4 && m["HOTA"] < 0.95, "HOTA {}", m["HOTA"]);
        assert!(m["IDSW"] > 0.0 && m["CLR_FP"] > 0.0 && m["CLR_FN"] > 0.0);
    }

    #[test]
    fn writes_the_trackeval_layout() {
        let dir = tempfile::tempdir().unwrap();
        let config = DatasetConfig {
            sequences: 2,
            frames: 30,
            objects: 5,
            ..Default::default()
        };
        let d = write_dataset(dir.path(), &config).unwrap();
        let e = crate::layout::evaluate_paths(&d.gt_root, &d.tracker_root, None).unwrap();
        assert_eq!(e.sequences.len(), 2);
        assert_eq!(e.combined.clear.frames, 60);
        assert_eq!(e.combined.count.gt_dets, 300);
    }
}

//! Diagnostics: one view rendered repeatedly on one thread (for perf).
use motdetr_geometry::Intrinsics;
use motdetr_synth::*;

fn main() {
    let mode = std::env::args().nth(1).unwrap_or_default();
    let shadows = mode != "noshadow";
    let params = PlantParams::default();
    let plant = Plant::generate(&params, 1);
    let scene = Scene::greenhouse(&plant, &params, 3);
    let cam = Intrinsics::realsense_l515_960x540();
    let views = RandomViews::default().sample_seeded(3, 1).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let opts = RenderOptions {
        shadows,
        ..RenderOptions::default()
    };
    let c0 = cpu_ns();
    let t = std::time::Instant::now();
    for _ in 0..3 {
        for v in &views {
            if mode == "depth" {
                std::hint::black_box(
                    pool.install(|| {
                        motdetr_synth::render::render_depth(&scene, &cam, &v.pose, 3.0)
                    }),
                );
            } else {
                std::hint::black_box(
                    pool.install(|| render(&scene, &cam, &v.pose, &Lighting::seeded(1), &opts)),
                );
            }
        }
    }
    eprintln!(
        "{:?} wall, {:.1} ms cpu per render ({mode})",
        t.elapsed() / 9,
        (cpu_ns() - c0) as f64 / 9e6
    );
}

/// CPU time of all threads of this process (ns), from /proc.
fn cpu_ns() -> u64 {
    std::fs::read_dir("/proc/self/task")
        .unwrap()
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

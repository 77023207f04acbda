//! Diagnostics: BVH traversal cost per primary ray and single-thread timings.
use motdetr_geometry::Intrinsics;
use motdetr_synth::render::{PixelRays, render_depth};
use motdetr_synth::*;
use std::time::Instant;

fn main() {
    let params = PlantParams::default();
    let plant = Plant::generate(&params, 1);
    let scene = Scene::greenhouse(&plant, &params, 3);
    println!(
        "prims {} bvh (nodes, depth) {:?}",
        scene.shapes.len(),
        scene.bvh.shape_stats()
    );
    let cam = Intrinsics::realsense_l515_960x540();
    let views = RandomViews::default().sample_seeded(3, 1).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    for v in &views {
        let rays = PixelRays::new(&cam, &v.pose);
        let (mut n, mut p, mut hits) = (0u64, 0u64, 0u64);
        for row in 0..540 {
            for col in 0..960 {
                let (ray, _) = rays.ray(col, row);
                let (a, b) = scene.bvh.traversal_cost(&ray, 1e-5, f32::INFINITY);
                n += a as u64;
                p += b as u64;
                hits += scene
                    .bvh
                    .intersect(&ray, 1e-5, f32::INFINITY, None)
                    .is_some() as u64;
            }
        }
        let px = 518400.0;
        let t = Instant::now();
        let bins = motdetr_synth::visibility::ScreenBins::new(&scene, &rays);
        println!("bins: {:?}", t.elapsed());
        let (mut walked, mut tested) = (0u64, 0u64);
        for row in 0..540 {
            for col in 0..960 {
                let (ray, _) = rays.ray(col as i32, row as i32);
                let (a, b) = bins.cost(&scene, &ray, col, row);
                walked += a as u64;
                tested += b as u64;
            }
        }
        println!(
            "bins built in {:?}: {:?}; per pixel walked {:.1} tested {:.1}",
            t.elapsed(),
            bins.stats(),
            walked as f64 / px,
            tested as f64 / px
        );
        let cpu0 = thread_cpu_ns();
        let t = Instant::now();
        let mut hint = None;
        let mut acc = 0.0f32;
        let mut stack = motdetr_synth::bvh::TraversalStack::default();
        for row in 0..540 {
            for col in 0..960 {
                let (ray, z) = rays.ray(col, row);
                if let Some(h) = motdetr_synth::render::trace_with(&mut stack, &scene, &ray, hint) {
                    hint = h.prim;
                    acc += h.t * z;
                }
            }
        }
        let cpu = (thread_cpu_ns() - cpu0) as f64 / 1e6;
        println!(
            "sequential depth: wall {:?}, thread cpu {cpu:.1} ms ({:.0} ns/ray) [{acc}]",
            t.elapsed(),
            cpu * 1e6 / px
        );
        let t = Instant::now();
        let _ = pool.install(|| render_depth(&scene, &cam, &v.pose, 3.0));
        let dt = t.elapsed();
        let t = Instant::now();
        let _ = pool.install(|| {
            render(
                &scene,
                &cam,
                &v.pose,
                &Lighting::seeded(1),
                &RenderOptions::default(),
            )
        });
        let dt2 = t.elapsed();
        println!(
            "nodes/ray {:.1} prims/ray {:.1} hit {:.1}% | 1 thread: depth {:?} full {:?}",
            n as f64 / px,
            p as f64 / px,
            100.0 * hits as f64 / px,
            dt,
            dt2
        );
    }
}

fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

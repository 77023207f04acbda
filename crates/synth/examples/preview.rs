//! Renders a few views of one plant to PNGs for looking at: `cargo run --release -p
//! motdetr-synth --example preview -- [OUT_DIR [SEED [WIDTH HEIGHT]]]` (OUT_DIR defaults to
//! `out/synth-preview`).
use motdetr_geometry::Intrinsics;
use motdetr_synth::preview::{depth_to_rgb, draw_boxes, save_png};
use motdetr_synth::*;
use rand::SeedableRng;
use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = PathBuf::from(args.get(1).cloned().unwrap_or("out/synth-preview".into()));
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let w: u32 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(480);
    let h: u32 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(270);
    std::fs::create_dir_all(&out).unwrap();
    let params = PlantParams::default();
    let t0 = std::time::Instant::now();
    let plant = Plant::generate(&params, seed);
    let scene = Scene::greenhouse(&plant, &params, 3);
    eprintln!(
        "plant: {} tomatoes, {} leaves, bounds {:?}; scene {} prims; {:?}",
        plant.num_tomatoes(),
        plant.leaves.len(),
        plant.bounds(),
        scene.shapes.len(),
        t0.elapsed()
    );
    let cam = Intrinsics::realsense_l515_960x540()
        .scaled(w as f64 / 960.0, h as f64 / 540.0)
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut views: Vec<_> = RandomViews::default().sample_n(4, &mut rng).unwrap();
    views.extend(
        RobotPath::default()
            .views(8)
            .unwrap()
            .into_iter()
            .step_by(3),
    );
    for (i, v) in views.iter().enumerate() {
        let light = Lighting::random(&mut rng);
        let t = std::time::Instant::now();
        let frame = render(&scene, &cam, &v.pose, &light, &RenderOptions::default());
        let dt = t.elapsed();
        let truths = tomato_truths(&frame, &scene, &cam, &v.pose);
        let rule = DropRule::for_image(w, h);
        let kept: Vec<_> = truths.iter().filter(|t| rule.keeps(t)).collect();
        eprintln!(
            "view {i}: {:?} render, {} visible tomatoes, {} kept",
            dt,
            truths.len(),
            kept.len()
        );
        save_png(&out.join(format!("v{i}_rgb.png")), w, h, &frame.rgb).unwrap();
        save_png(
            &out.join(format!("v{i}_depth.png")),
            w,
            h,
            &depth_to_rgb(&frame.depth, 0.2, 2.0),
        )
        .unwrap();
        let mut boxed = frame.rgb.clone();
        let boxes: Vec<_> = kept.iter().map(|t| (t.bbox, [255, 255, 0])).collect();
        draw_boxes(&mut boxed, w, h, &boxes, 1);
        save_png(&out.join(format!("v{i}_boxes.png")), w, h, &boxed).unwrap();
    }
}

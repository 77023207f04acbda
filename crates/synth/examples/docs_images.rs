//! The README's sample renders: `cargo run --release -p motdetr-synth --example docs_images
//! -- docs/img` writes `synth_rgb.png`, `synth_depth.png` and `synth_boxes.png` (480 x 270,
//! plant seed 3, its first random 5-DoF view, the dataset's light for that view).
use motdetr_geometry::Intrinsics;
use motdetr_synth::preview::{depth_to_rgb, draw_boxes, save_png};
use motdetr_synth::*;
use rand::SeedableRng;
use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or("docs/img".into()));
    std::fs::create_dir_all(&out).expect("output folder");
    let (w, h) = (480, 270);
    let params = PlantParams::default();
    let plant = Plant::generate(&params, 3);
    let scene = Scene::greenhouse(&plant, &params, 3);
    let cam = Intrinsics::realsense_l515_960x540()
        .scaled(0.5, 0.5)
        .expect("camera");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let view = RandomViews::default().sample_n(1, &mut rng).expect("view")[0];
    let light = Lighting::random(&mut rng);
    let frame = render(&scene, &cam, &view.pose, &light, &RenderOptions::default());
    let rule = DropRule::for_image(w, h);
    let truths: Vec<_> = tomato_truths(&frame, &scene, &cam, &view.pose)
        .into_iter()
        .filter(|t| rule.keeps(t))
        .collect();
    save_png(&out.join("synth_rgb.png"), w, h, &frame.rgb).expect("png");
    save_png(
        &out.join("synth_depth.png"),
        w,
        h,
        &depth_to_rgb(&frame.depth, 0.2, 2.5),
    )
    .expect("png");
    let mut boxed = frame.rgb.clone();
    let boxes: Vec<_> = truths.iter().map(|t| (t.bbox, [255, 240, 0])).collect();
    draw_boxes(&mut boxed, w, h, &boxes, 1);
    save_png(&out.join("synth_boxes.png"), w, h, &boxed).expect("png");
    println!(
        "{} tomatoes annotated: {:?}",
        truths.len(),
        truths
            .iter()
            .map(|t| (t.track_id, (t.visible_fraction * 100.0).round() / 100.0))
            .collect::<Vec<_>>()
    );
}

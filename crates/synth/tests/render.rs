//! Renderer and ground-truth tests: exact depth, tight boxes, visible fractions,
//! determinism across thread counts.

use motdetr_geometry::{CameraPose, Intrinsics};
use motdetr_synth::label::Label;
use motdetr_synth::primitive::{Shape, V3};
use motdetr_synth::render::render_depth;
use motdetr_synth::scene::{Material, SceneBuilder, Surface};
use motdetr_synth::truss::Tomato;
use motdetr_synth::*;
use nalgebra::{Point3, Vector3};

fn lone_tomato_scene(centre: [f64; 3], radius: f64) -> Scene {
    let mut b = SceneBuilder::new();
    let tomato = Tomato {
        track_id: 1,
        centre: Point3::from(centre),
        radius,
        flatten: 1.0,
        ripeness: 1.0,
        phytomer: 0,
        index_in_truss: 0,
    };
    // Through the public plant path would need a whole plant; build the primitive directly.
    b.push(
        Shape::Spheroid {
            centre: V3::new(centre[0] as f32, centre[1] as f32, centre[2] as f32),
            radius: radius as f32,
            flatten: 1.0,
        },
        Surface {
            material: Material::Tomato {
                ripeness: 1.0,
                tint: 0.0,
            },
            label: Label::Tomato(1),
            seed: 0,
        },
    );
    b.push_tomato_record(tomato);
    b.build()
}

/// f64 analytic z-depth of the ray through pixel (col, row) against the sphere, and the
/// discriminant margin (how far from grazing).
fn analytic_depth(
    cam: &Intrinsics,
    pose: &CameraPose,
    col: u32,
    row: u32,
    c: [f64; 3],
    r: f64,
) -> Option<(f64, f64)> {
    let d_cam = cam.ray(col as f64, row as f64);
    let d = pose.camera_to_world.rotation * d_cam;
    let o = pose.centre();
    let oc = o - Point3::from(c);
    let a = d.dot(&d);
    let b = oc.dot(&d);
    let cc = oc.dot(&oc) - r * r;
    let h = b * b - a * cc;
    if h < 0.0 {
        return None;
    }
    let t = (-b - h.sqrt()) / a; // d has camera z = 1: t is the z-depth
    Some((t, h / (b * b)))
}

#[test]
fn lone_sphere_depth_is_analytic() {
    let cam = Intrinsics::realsense_l515_960x540()
        .scaled(0.5, 0.5)
        .unwrap();
    let (c, r) = ([0.05, 0.02, 1.0], 0.12);
    let scene = lone_tomato_scene(c, r);
    let pose = CameraPose::look_at(
        Point3::new(0.3, -0.7, 1.2),
        Point3::new(0.0, 0.0, 1.0),
        Vector3::z(),
    )
    .unwrap();
    let frame = render(
        &scene,
        &cam,
        &pose,
        &Lighting::neutral(),
        &RenderOptions::default(),
    );
    let depth_only = render_depth(&scene, &cam, &pose, 3.0);
    let (mut checked, mut max_err) = (0, 0.0f64);
    for row in 0..cam.height() {
        for col in 0..cam.width() {
            let k = (row * cam.width() + col) as usize;
            match analytic_depth(&cam, &pose, col, row, c, r) {
                Some((z, margin)) if margin > 1e-4 => {
                    assert_eq!(
                        frame.labels[k],
                        Label::Tomato(1).to_u32(),
                        "pixel {col},{row}"
                    );
                    let err = (frame.depth[k] as f64 - z).abs();
                    max_err = max_err.max(err);
                    assert!(err < 2e-5, "pixel {col},{row}: {} vs {z}", frame.depth[k]);
                    assert_eq!(frame.depth[k].to_bits(), depth_only[k].to_bits());
                    checked += 1;
                }
                None => {
                    assert_eq!(
                        frame.labels[k],
                        Label::Nothing.to_u32(),
                        "pixel {col},{row}"
                    );
                    assert!(frame.depth[k].is_nan());
                }
                _ => {} // grazing: either answer is right
            }
        }
    }
    assert!(checked > 5000, "only {checked} pixels on the sphere");
    assert!(max_err < 2e-5, "{max_err}");
}

#[test]
fn depth_beyond_range_is_no_return() {
    let cam = Intrinsics::new(100.0, 100.0, 31.5, 23.5, 64, 48).unwrap();
    let scene = lone_tomato_scene([0.0, 0.0, 1.0], 0.3);
    let near = CameraPose::look_at(
        Point3::new(0.0, -2.0, 1.0),
        Point3::new(0.0, 0.0, 1.0),
        Vector3::z(),
    )
    .unwrap();
    let far = CameraPose::look_at(
        Point3::new(0.0, -4.0, 1.0),
        Point3::new(0.0, 0.0, 1.0),
        Vector3::z(),
    )
    .unwrap();
    let opts = RenderOptions::default();
    let centre = (24 * 64 + 32) as usize;
    let f = render(&scene, &cam, &near, &Lighting::neutral(), &opts);
    assert!((f.depth[centre] - 1.7).abs() < 1e-3, "{}", f.depth[centre]);
    let f = render(&scene, &cam, &far, &Lighting::neutral(), &opts);
    assert!(f.depth[centre].is_nan());
    // Still labelled: the colour camera sees it.
    assert_eq!(f.labels[centre], Label::Tomato(1).to_u32());
}

#[test]
fn visible_fraction_of_a_lone_tomato() {
    let cam = Intrinsics::new(300.0, 300.0, 79.5, 59.5, 160, 120).unwrap();
    let scene = lone_tomato_scene([0.0, 0.0, 1.0], 0.03);
    // Fully in view: exactly 1.
    let pose = CameraPose::look_at(
        Point3::new(0.0, -0.6, 1.0),
        Point3::new(0.0, 0.0, 1.0),
        Vector3::z(),
    )
    .unwrap();
    let f = render(
        &scene,
        &cam,
        &pose,
        &Lighting::neutral(),
        &RenderOptions::default(),
    );
    let t = tomato_truths(&f, &scene, &cam, &pose);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].visible_fraction, 1.0);
    assert_eq!(t[0].visible_pixels, t[0].unoccluded_pixels);
    // Centred on the left image border: about half is in the image.
    let edge = CameraPose::look_at(
        Point3::new(0.16, -0.6, 1.0),
        Point3::new(0.16, 0.0, 1.0),
        Vector3::z(),
    )
    .unwrap();
    let u = cam
        .project(&edge.world_to_camera_point(&Point3::new(0.0, 0.0, 1.0)))
        .unwrap()
        .0;
    assert!((u + 0.5).abs() < 1e-6, "{u}");
    let f = render(
        &scene,
        &cam,
        &edge,
        &Lighting::neutral(),
        &RenderOptions::default(),
    );
    let t = tomato_truths(&f, &scene, &cam, &edge);
    assert!(
        (t[0].visible_fraction - 0.5).abs() < 0.05,
        "{}",
        t[0].visible_fraction
    );
    assert_eq!(t[0].bbox.x, 0.0);
}

#[test]
fn boxes_are_tight_on_the_masks() {
    let params = PlantParams::default();
    let plant = Plant::generate(&params, 5);
    let scene = Scene::greenhouse(&plant, &params, 2);
    let cam = Intrinsics::realsense_l515_960x540()
        .scaled(0.4, 0.4)
        .unwrap();
    let views = RandomViews::default().sample_seeded(4, 5).unwrap();
    let mut seen = 0;
    for v in &views {
        let f = render(
            &scene,
            &cam,
            &v.pose,
            &Lighting::seeded(1),
            &RenderOptions::default(),
        );
        let truths = tomato_truths(&f, &scene, &cam, &v.pose);
        for t in &truths {
            let code = Label::Tomato(t.track_id).to_u32();
            let (x0, y0) = (t.bbox.x as u32, t.bbox.y as u32);
            let (x1, y1) = (x0 + t.bbox.w as u32 - 1, y0 + t.bbox.h as u32 - 1);
            let mut count = 0;
            let (mut top, mut bottom, mut left, mut right) = (false, false, false, false);
            for row in 0..f.height {
                for col in 0..f.width {
                    if f.labels[(row * f.width + col) as usize] != code {
                        continue;
                    }
                    count += 1;
                    assert!(
                        col >= x0 && col <= x1 && row >= y0 && row <= y1,
                        "pixel outside its box"
                    );
                    top |= row == y0;
                    bottom |= row == y1;
                    left |= col == x0;
                    right |= col == x1;
                }
            }
            assert!(
                top && bottom && left && right,
                "box not tight: {:?}",
                t.bbox
            );
            assert_eq!(count, t.visible_pixels);
            assert!(t.visible_fraction > 0.0 && t.visible_fraction <= 1.0);
            seen += 1;
        }
    }
    assert!(seen > 5, "only {seen} tomatoes seen");
}

#[test]
fn output_does_not_depend_on_the_thread_count() {
    let params = PlantParams::default();
    let plant = Plant::generate(&params, 9);
    let scene = Scene::greenhouse(&plant, &params, 2);
    let cam = Intrinsics::realsense_l515_960x540()
        .scaled(0.25, 0.25)
        .unwrap();
    let v = RandomViews::default().sample_seeded(1, 9).unwrap()[0];
    let light = Lighting::seeded(4);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let a = one.install(|| render(&scene, &cam, &v.pose, &light, &RenderOptions::default()));
    let b = three.install(|| render(&scene, &cam, &v.pose, &light, &RenderOptions::default()));
    assert_eq!(a.rgb, b.rgb);
    assert_eq!(a.labels, b.labels);
    assert_eq!(
        a.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
        b.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
    );
}

#[test]
fn drop_rule_scales_with_the_image() {
    assert_eq!(DropRule::for_image(960, 540).min_pixels, 50);
    assert_eq!(DropRule::for_image(480, 270).min_pixels, 13);
    assert_eq!(DropRule::for_image(64, 36).min_pixels, 4);
}

#[test]
fn screen_binning_finds_the_same_hits_as_the_bvh() {
    use motdetr_synth::render::{PixelRays, trace};
    use motdetr_synth::visibility::ScreenBins;
    let params = PlantParams::default();
    let plant = Plant::generate(&params, 11);
    let scene = Scene::greenhouse(&plant, &params, 2);
    let cam = Intrinsics::realsense_l515_960x540()
        .scaled(0.3, 0.3)
        .unwrap();
    let (mut hits, mut differ) = (0, 0);
    for v in RandomViews::default().sample_seeded(4, 11).unwrap() {
        let rays = PixelRays::new(&cam, &v.pose);
        let bins = ScreenBins::new(&scene, &rays);
        for row in 0..cam.height() as usize {
            for col in 0..cam.width() as usize {
                let (ray, _) = rays.ray(col as i32, row as i32);
                let a = bins.trace(&scene, &ray, col, row);
                let b = trace(&scene, &ray, None);
                match (a, b) {
                    (Some(a), Some(b)) => {
                        hits += 1;
                        // Equal distance; the primitive may differ only on exact ties.
                        if a.prim != b.prim || a.t != b.t {
                            assert!(
                                (a.t - b.t).abs() < 1e-6,
                                "pixel {col},{row}: {a:?} vs {b:?}"
                            );
                            differ += 1;
                        }
                    }
                    (None, None) => {}
                    (a, b) => panic!("pixel {col},{row}: {a:?} vs {b:?}"),
                }
            }
        }
    }
    assert!(hits > 10_000);
    assert!(differ * 1000 < hits, "{differ} of {hits} differ");
}

//! Plant generator tests: phytomer pattern, tomato counts and ids, plant box, no
//! interpenetrating fruit, determinism, PLY export.

use motdetr_synth::lsystem::Module;
use motdetr_synth::mesh::{Tessellation, TriMesh};
use motdetr_synth::params::PlantBox;
use motdetr_synth::*;

#[test]
fn phytomers_are_three_leaves_then_a_truss() {
    let params = PlantParams::default();
    for seed in 0..25 {
        let plant = Plant::generate(&params, seed);
        let d = &plant.derivation;
        let pattern = d.organ_pattern();
        let p = d.phytomers as usize;
        assert!((6..=8).contains(&p));
        assert_eq!(
            &pattern[..4 * p],
            "LLLT".repeat(p),
            "seed {seed}: {pattern}"
        );
        assert!(pattern[4 * p..].chars().all(|c| c == 'L'));
        assert_eq!(plant.trusses.len(), p);
        assert_eq!(plant.leaves.len(), pattern.matches('L').count());
        // Each truss of phytomer k sits above the three leaves of phytomer k.
        for (k, t) in plant.trusses.iter().enumerate() {
            assert_eq!(t.traits.phytomer as usize, k);
            let leaves: Vec<_> = plant
                .leaves
                .iter()
                .filter(|l| l.traits.phytomer as usize == k && !l.traits.young)
                .collect();
            assert_eq!(leaves.len(), 3);
            assert!(leaves.iter().all(|l| l.anchor.z <= t.anchor.z + 1e-9));
        }
    }
}

#[test]
fn tomato_counts_and_track_ids() {
    let params = PlantParams::default();
    for seed in 0..25 {
        let plant = Plant::generate(&params, seed);
        let mut expected = 0;
        for m in &plant.derivation.modules {
            if let Module::Truss(t) = m {
                assert!((3..=8).contains(&t.fruits));
                expected += t.fruits as usize;
            }
        }
        for t in &plant.trusses {
            assert_eq!(t.tomatoes.len(), t.traits.fruits as usize);
            assert_eq!(t.calyces.len(), t.tomatoes.len());
        }
        assert_eq!(plant.num_tomatoes(), expected);
        let ids: Vec<u32> = plant.tomatoes().map(|t| t.track_id).collect();
        assert_eq!(ids, (1..=expected as u32).collect::<Vec<_>>());
        for t in plant.tomatoes() {
            assert!(
                t.radius > 0.005 && t.radius <= params.fruit_radius.hi * 1.08,
                "radius {}",
                t.radius
            );
            assert!((0.0..=1.0).contains(&t.ripeness));
        }
    }
}

#[test]
fn plants_fit_the_synthetic_limits_and_fruit_do_not_overlap() {
    let params = PlantParams::default();
    let limits = PlantBox::SYNTHETIC_LIMITS;
    for seed in 0..40 {
        let plant = Plant::generate(&params, seed);
        let (lo, hi) = plant.bounds();
        for k in 0..3 {
            assert!(
                lo[k] >= limits.min[k] && hi[k] <= limits.max[k],
                "seed {seed}: axis {k}: {lo:?} {hi:?}"
            );
        }
        assert!(
            plant.stem_height() > 1.5 && plant.stem_height() <= 2.1,
            "{}",
            plant.stem_height()
        );
        let fruit: Vec<_> = plant.tomatoes().collect();
        for (i, a) in fruit.iter().enumerate() {
            for b in &fruit[..i] {
                let d = (a.centre - b.centre).norm();
                assert!(
                    d >= a.radius + b.radius,
                    "seed {seed}: tomatoes {} and {} overlap",
                    a.track_id,
                    b.track_id
                );
            }
            for s in &plant.stem {
                assert!(
                    s.axis_distance(&a.centre) >= a.radius + s.radius,
                    "seed {seed}: tomato {} in the stem",
                    a.track_id
                );
            }
        }
    }
}

#[test]
fn same_seed_same_plant() {
    let params = PlantParams::default();
    assert_eq!(Plant::generate(&params, 17), Plant::generate(&params, 17));
    assert_ne!(Plant::generate(&params, 17), Plant::generate(&params, 18));
}

#[test]
fn ply_export_reads_back() {
    let plant = Plant::generate(&PlantParams::default(), 3);
    let mesh = TriMesh::from_plant(&plant, &Tessellation::default());
    assert!(mesh.faces.len() > 10_000);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("plant.ply");
    mesh.write_ply(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let text = String::from_utf8_lossy(&bytes[..400.min(bytes.len())]).to_string();
    assert!(text.starts_with("ply\nformat binary_little_endian 1.0\n"));
    assert!(text.contains(&format!("element vertex {}\n", mesh.vertices.len())));
    assert!(text.contains(&format!("element face {}\n", mesh.faces.len())));
    let back = TriMesh::read_ply(&path).unwrap();
    assert_eq!(back, mesh);
    // Truncated files are errors, not panics.
    std::fs::write(&path, &bytes[..bytes.len() - 7]).unwrap();
    assert!(
        TriMesh::read_ply(&path)
            .unwrap_err()
            .to_string()
            .contains("bytes, expected")
    );
    std::fs::write(&path, b"plx\n").unwrap();
    assert!(TriMesh::read_ply(&path).is_err());
}

#[test]
fn mesh_surfaces_match_the_analytic_tomato() {
    // Every tessellated tomato vertex lies on its spheroid.
    let plant = Plant::generate(&PlantParams::default(), 4);
    let t = plant.tomatoes().next().unwrap();
    let mut m = TriMesh::default();
    let shape = motdetr_synth::primitive::Shape::Spheroid {
        centre: nalgebra::Vector3::new(t.centre.x as f32, t.centre.y as f32, t.centre.z as f32),
        radius: t.radius as f32,
        flatten: t.flatten as f32,
    };
    m.push_shape(&shape, [0, 0, 0], &Tessellation::default());
    for v in &m.vertices {
        let d = [
            v[0] as f64 - t.centre.x,
            v[1] as f64 - t.centre.y,
            (v[2] as f64 - t.centre.z) / t.flatten,
        ];
        let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        assert!((r - t.radius).abs() < 1e-5, "{r} vs {}", t.radius);
    }
}

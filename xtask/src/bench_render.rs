//! `cargo xtask bench-render`: milliseconds per RGB-D view of the synth renderer, against
//! Open3D's `RaycastingScene` casting the same scene (exported as PLY) from the same
//! cameras, in the same run.
//!
//! ```text
//! cargo xtask bench-render [--seed S] [--views N] [--reps R] [--threads 2]
//!                          [--width 960 --height 540] [--python python3]
//!                          [--out DIR]
//! ```
//! Rows of the table (median and best over `views x reps` timed renders):
//! * synth RGB-D: the full renderer with its default options (RGB with shading, texture,
//!   highlights, sensor noise; depth; instance labels);
//! * synth RGB-D with cast shadows (one BVH shadow ray per lit pixel);
//! * synth depth only: primary rays only, what `cast_rays` computes;
//! * Open3D cast_rays: `RaycastingScene.cast_rays` on the exported mesh (its first call,
//!   which builds Embree's BVH, excluded and printed separately).
//!
//! The two depth maps are compared pixel by pixel (the mesh is a tessellation of the
//! analytic primitives, so they agree to a few millimetres except along silhouettes).
//! Open3D's threads are not limited (TBB takes every core): run on a machine with
//! `--threads` cores, as the 2-core development machines are.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::Context;
use motdetr_eval::out_folder::{OutFolderError, Owner, reuse};
use motdetr_geometry::Intrinsics;
use motdetr_synth::mesh::{Tessellation, TriMesh};
use motdetr_synth::render::render_depth;
use motdetr_synth::{
    DepthAgreement, Lighting, Plant, PlantParams, RandomViews, RenderOptions, Scene, render,
};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Random 5-DoF views to time.
    #[arg(long, default_value_t = 5)]
    pub views: usize,
    /// Timed repetitions per view.
    #[arg(long, default_value_t = 5)]
    pub reps: usize,
    /// Renderer threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    #[arg(long, default_value_t = 960)]
    pub width: u32,
    #[arg(long, default_value_t = 540)]
    pub height: u32,
    #[arg(long, default_value_t = 3)]
    pub background_plants: usize,
    /// Python with open3d and numpy: a program found on PATH or a path (for example a
    /// venv's, `python3 -m venv "$VENV" && "$VENV/bin/pip" install open3d`, then
    /// `--python "$VENV/bin/python"`); the Open3D rows are skipped when it fails.
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// Scratch folder for the mesh, cameras and Open3D depth maps: created, or reused when
    /// it is empty or an earlier bench-render's (it holds the marker file
    /// `.motdetr-bench-render`); any other folder is refused unless `--overwrite` is given.
    #[arg(long, default_value = "target/bench-render")]
    pub out: PathBuf,
    /// Write the scratch files into a non-empty `--out` that is not an earlier
    /// bench-render's, replacing files of the same names (scene.ply, cameras.json, ...).
    #[arg(long)]
    pub overwrite: bool,
}

/// Marks a folder as bench-render's scratch folder, which a later run may write into.
const MARKER: &str = ".motdetr-bench-render";

/// The scratch folder's owner (`motdetr_eval::out_folder::reuse`).
const OWNER: Owner<'static> = Owner {
    marker: MARKER,
    marker_text: "Scratch folder of `cargo xtask bench-render`, which rewrites its files.\n",
    tmp_suffix: "bench-render-tmp",
};

/// Creates `out`, or accepts it when it is empty, an earlier bench-render's or
/// `overwrite` is set; refuses any other folder before anything is written.
fn prepare_out(out: &Path, overwrite: bool) -> anyhow::Result<()> {
    reuse(out, &OWNER, overwrite).map_err(|e| match e {
        OutFolderError::NotAFolder { .. } => {
            anyhow::anyhow!("--out {} exists and is not a folder", out.display())
        }
        OutFolderError::NotOurs { .. } => anyhow::anyhow!(
            "--out {} is not empty and is not an earlier bench-render folder (no {MARKER} \
             file): nothing was written; choose another --out, or pass --overwrite to write \
             the scratch files into it",
            out.display()
        ),
        e => e.into(),
    })
}

/// CPU time of all threads of this process (ns), from `/proc/self/task/*/schedstat`
/// (Linux; 0 elsewhere). Wall time on a shared 2-core machine swings with the other
/// processes; CPU time much less.
fn cpu_ns() -> u64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0;
    };
    tasks
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

fn stats(ms: &[f64]) -> (f64, f64) {
    let mut v = ms.to_vec();
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0])
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.width == 0 || args.height == 0 || args.views == 0 || args.reps == 0 {
        anyhow::bail!("--width, --height, --views and --reps must be at least 1");
    }
    let cam = Intrinsics::realsense_l515_960x540().resized(args.width, args.height)?;
    prepare_out(&args.out, args.overwrite)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.max(1))
        .build()?;

    let params = PlantParams::default();
    let t = Instant::now();
    let plant = Plant::generate(&params, args.seed);
    let scene = Scene::greenhouse(&plant, &params, args.background_plants);
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let views = RandomViews::default().sample_seeded(args.views, args.seed)?;
    // Default options (no cast shadows), and the same with cast shadows.
    let opts = RenderOptions::default();
    let shadowed = RenderOptions {
        shadows: true,
        ..opts
    };

    // Warm up caches and the thread pool.
    pool.install(|| render(&scene, &cam, &views[0].pose, &Lighting::seeded(0), &opts));
    let (mut full, mut flat, mut depth_only) = (Vec::new(), Vec::new(), Vec::new());
    let mut cpu = [0u64; 3];
    let mut ours = Vec::new();
    for (i, v) in views.iter().enumerate() {
        let light = Lighting::seeded(args.seed + i as u64);
        for _ in 0..args.reps {
            let (t, c) = (Instant::now(), cpu_ns());
            std::hint::black_box(pool.install(|| render(&scene, &cam, &v.pose, &light, &opts)));
            full.push(t.elapsed().as_secs_f64() * 1e3);
            cpu[0] += cpu_ns() - c;
            let (t, c) = (Instant::now(), cpu_ns());
            std::hint::black_box(pool.install(|| render(&scene, &cam, &v.pose, &light, &shadowed)));
            flat.push(t.elapsed().as_secs_f64() * 1e3);
            cpu[1] += cpu_ns() - c;
            let (t, c) = (Instant::now(), cpu_ns());
            let d = std::hint::black_box(
                pool.install(|| render_depth(&scene, &cam, &v.pose, opts.max_depth)),
            );
            depth_only.push(t.elapsed().as_secs_f64() * 1e3);
            cpu[2] += cpu_ns() - c;
            if ours.len() == i {
                ours.push(d);
            }
        }
    }
    let runs = (args.views * args.reps) as f64;
    let cpu_ms = cpu.map(|c| c as f64 / 1e6 / runs);

    // The same scene and cameras for Open3D.
    let t = Instant::now();
    let mesh = TriMesh::from_scene(&scene, &Tessellation::default());
    let mesh_path = args.out.join("scene.ply");
    mesh.write_ply(&mesh_path)?;
    let mesh_ms = t.elapsed().as_secs_f64() * 1e3;
    let cameras: Vec<serde_json::Value> = views
        .iter()
        .map(|v| {
            let r = v.pose.camera_to_world.rotation.to_rotation_matrix();
            let m = r.matrix();
            let c = v.pose.centre();
            serde_json::json!({
                "rotation": [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]],
                "translation": [c.x, c.y, c.z],
            })
        })
        .collect();
    let out_abs = std::fs::canonicalize(&args.out)?;
    let config = serde_json::json!({
        "mesh": std::fs::canonicalize(&mesh_path)?,
        "out_dir": out_abs,
        "reps": args.reps,
        "max_depth": opts.max_depth,
        "intrinsics": cam,
        "cameras": cameras,
    });
    let config_path = args.out.join("cameras.json");
    std::fs::write(&config_path, serde_json::to_vec_pretty(&config)?)?;
    let script_path = args.out.join("open3d_raycast.py");
    std::fs::write(&script_path, include_str!("../scripts/open3d_raycast.py"))?;
    let o3d = Command::new(&args.python)
        .arg(&script_path)
        .arg(&config_path)
        .output();

    println!(
        "scene: seed {}, {} tomatoes on the main plant, {} background plants, {} analytic primitives (built in {:.0} ms); mesh {} triangles (PLY in {:.0} ms)",
        args.seed,
        plant.num_tomatoes(),
        args.background_plants,
        scene.shapes.len(),
        build_ms,
        mesh.faces.len(),
        mesh_ms
    );
    println!(
        "camera: {} x {}, {} random 5-DoF views x {} reps, renderer on {} threads\n",
        args.width, args.height, args.views, args.reps, args.threads
    );
    println!(
        "| what | median wall ms / view | best wall ms / view | CPU ms / view (all threads) |"
    );
    println!("|---|---|---|---|");
    for (k, (name, ms)) in [
        (
            "synth RGB-D + labels (default: shaded, no cast shadows)",
            &full,
        ),
        ("synth RGB-D + labels, with cast shadows", &flat),
        ("synth depth only (primary rays)", &depth_only),
    ]
    .into_iter()
    .enumerate()
    {
        let (m, b) = stats(ms);
        println!("| {name} | {m:.1} | {b:.1} | {:.1} |", cpu_ms[k]);
    }
    match o3d {
        Ok(out) if out.status.success() => {
            let text = String::from_utf8_lossy(&out.stdout);
            let line = text.lines().last().unwrap_or("");
            let r: serde_json::Value = serde_json::from_str(line)
                .with_context(|| format!("Open3D script printed `{line}`"))?;
            let cast: Vec<f64> = r["cast_ms"]
                .as_array()
                .into_iter()
                .flatten()
                .flat_map(|v| v.as_array().cloned().unwrap_or_default())
                .filter_map(|x| x.as_f64())
                .collect();
            let (m, b) = stats(&cast);
            let o3d_cpu: Vec<f64> = r["cast_cpu_ms"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|x| x.as_f64())
                .collect();
            let o3d_cpu = o3d_cpu.iter().sum::<f64>() / o3d_cpu.len().max(1) as f64;
            println!(
                "| Open3D {} RaycastingScene.cast_rays ({} triangles) | {m:.1} | {b:.1} | {o3d_cpu:.1} |",
                r["open3d"].as_str().unwrap_or("?"),
                r["triangles"]
            );
            let (fm, _) = stats(&full);
            let (dm, _) = stats(&depth_only);
            println!(
                "\nspeed-up over Open3D cast_rays: full RGB-D render {:.2}x (median wall) / {:.2}x (CPU); depth only {:.2}x / {:.2}x.\nOpen3D extras: mesh load + add {:.0} ms, first cast (BVH build) {:.0} ms, numpy ray generation {:.0} ms / view",
                m / fm,
                o3d_cpu / cpu_ms[0],
                m / dm,
                o3d_cpu / cpu_ms[2],
                r["load_and_add_ms"].as_f64().unwrap_or(f64::NAN),
                r["first_cast_ms"].as_f64().unwrap_or(f64::NAN),
                stats(
                    &r["ray_generation_ms"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .filter_map(|x| x.as_f64())
                        .collect::<Vec<_>>()
                )
                .0,
            );
            // Depth agreement.
            let mut agree = DepthAgreement::new(0.002);
            for (i, d) in ours.iter().enumerate() {
                let bytes = std::fs::read(out_abs.join(format!("o3d_depth_{i}.f32")))?;
                let theirs: Vec<f32> = bytes
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                agree
                    .add(d, &theirs)
                    .map_err(|e| anyhow::anyhow!("Open3D depth {i}: {e}"))?;
            }
            let n = agree.pixels;
            println!(
                "depth agreement over {n} pixels: both valid {:.2} %, within 2 mm {:.2} % of those (median |diff| {:.2} mm); return only in synth {:.3} %, only in Open3D {:.3} %",
                100.0 * agree.both as f64 / n as f64,
                100.0 * agree.close as f64 / agree.both.max(1) as f64,
                agree.median_diff() * 1e3,
                100.0 * agree.only_first as f64 / n as f64,
                100.0 * agree.only_second as f64 / n as f64
            );
        }
        Ok(out) => println!(
            "| Open3D | (failed: {}) | |\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .rev()
                .take(3)
                .collect::<Vec<_>>()
                .join("\n")
        ),
        Err(e) => println!("| Open3D | (not run: `{}`: {e}) | |", args.python),
    }
    Ok(())
}

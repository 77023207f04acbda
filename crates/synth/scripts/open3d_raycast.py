"""Open3D peer of `cargo xtask bench-render` (`motdetr_synth::render_bench`): ray-casts the
exported scene mesh from the same cameras (same intrinsics, poses and pixel-centre rays) with RaycastingScene.

Usage: python open3d_raycast.py CONFIG.json
CONFIG: {"mesh": PLY, "out_dir": DIR, "reps": R, "max_depth": D,
         "intrinsics": {"fx","fy","cx","cy","width","height"},
         "cameras": [{"rotation": 3x3 row-major camera->world, "translation": [x,y,z]}]}
Writes DIR/o3d_depth_<i>.f32 (z-depth, float32 little-endian, NaN = no return) and prints
one JSON line with the timings (milliseconds, per view, wall clock and process CPU time of
all threads; first cast excluded: it builds the BVH, reported separately).
"""
import json
import sys
import time

import numpy as np
import open3d as o3d


def main():
    cfg = json.load(open(sys.argv[1]))
    k = cfg["intrinsics"]
    w, h = int(k["width"]), int(k["height"])
    t0 = time.perf_counter()
    mesh = o3d.t.io.read_triangle_mesh(cfg["mesh"])
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(mesh)
    load_ms = (time.perf_counter() - t0) * 1e3
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    # Pixel centres in the OpenCV convention: (u, v) = (col, row); z component 1, so the
    # parametric t_hit is the z-depth.
    d_cam = np.stack([(cols - k["cx"]) / k["fx"], (rows - k["cy"]) / k["fy"], np.ones_like(cols)], -1)
    per_view, ray_ms, cpu_ms, first_ms = [], [], [], None
    for i, cam in enumerate(cfg["cameras"]):
        r = np.array(cam["rotation"], dtype=np.float64)
        t = np.array(cam["translation"], dtype=np.float64)
        t1 = time.perf_counter()
        dirs = d_cam @ r.T
        rays = np.concatenate([np.broadcast_to(t, dirs.shape), dirs], -1).astype(np.float32)
        rays_t = o3d.core.Tensor(rays)
        ray_ms.append((time.perf_counter() - t1) * 1e3)
        if first_ms is None:
            t1 = time.perf_counter()
            scene.cast_rays(rays_t)
            first_ms = (time.perf_counter() - t1) * 1e3
        times = []
        c1 = time.process_time()
        for _ in range(int(cfg["reps"])):
            t1 = time.perf_counter()
            ans = scene.cast_rays(rays_t)
            t_hit = ans["t_hit"].numpy()
            times.append((time.perf_counter() - t1) * 1e3)
        cpu_ms.append((time.process_time() - c1) * 1e3 / int(cfg["reps"]))
        per_view.append(times)
        depth = t_hit.astype(np.float32)
        depth[~np.isfinite(depth) | (depth > cfg["max_depth"])] = np.nan
        depth.astype("<f4").tofile(f'{cfg["out_dir"]}/o3d_depth_{i}.f32')
    print(json.dumps({
        "open3d": o3d.__version__,
        "triangles": int(mesh.triangle.indices.shape[0]),
        "load_and_add_ms": load_ms,
        "first_cast_ms": first_ms,
        "ray_generation_ms": ray_ms,
        "cast_ms": per_view,
        "cast_cpu_ms": cpu_ms,
    }))


if __name__ == "__main__":
    main()

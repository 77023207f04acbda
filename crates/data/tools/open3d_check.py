"""Cross-check our PCD files with Open3D (a dev check, not a product dependency).

    python3 -m venv "$VENV" && "$VENV/bin/pip" install open3d   # VENV: a folder outside the repo
    cargo run --release -p motdetr-data --example pcd_interop -- write out/pcdcheck
    "$VENV/bin/python" crates/data/tools/open3d_check.py out/pcdcheck <path-to-example-binary>

1. Open3D reads our binary and ASCII files: same points (NaN kept), same colours.
2. Open3D writes binary, ASCII and binary_compressed files; our reader reads them back.
"""
import json, subprocess, sys
import numpy as np
import open3d as o3d

d, example = sys.argv[1], sys.argv[2]
exp = json.load(open(f"{d}/expected.json"))
pts = np.array([p if p is not None else [np.nan] * 3 for p in exp["points"]], dtype=np.float64)
cols = np.array(exp["colors"], dtype=np.float64) / 255.0
ok = True
for name in ["binary", "ascii"]:
    pc = o3d.io.read_point_cloud(f"{d}/{name}.pcd", remove_nan_points=False, remove_infinite_points=False)
    p, c = np.asarray(pc.points), np.asarray(pc.colors)
    same_p = p.shape == pts.shape and np.allclose(p, pts, equal_nan=True, atol=1e-7)
    same_c = c.shape == cols.shape and np.allclose(c, cols, atol=1e-9)
    print(f"open3d reads our {name}: {len(p)} points, points equal: {same_p}, colours equal: {same_c}")
    ok &= same_p and same_c

# Open3D writes, we read. Open3D drops organisation (WIDTH = n, HEIGHT = 1).
valid = ~np.isnan(pts[:, 0])
pc = o3d.geometry.PointCloud()
pc.points = o3d.utility.Vector3dVector(pts[valid])
pc.colors = o3d.utility.Vector3dVector(cols[valid])
for name, ascii_, comp in [("o3d_binary", False, False), ("o3d_ascii", True, False), ("o3d_compressed", False, True)]:
    path = f"{d}/{name}.pcd"
    o3d.io.write_point_cloud(path, pc, write_ascii=ascii_, compressed=comp)
    out = json.loads(subprocess.check_output([example, "read", path]))
    got_p = np.array(out["points"], dtype=np.float64)
    got_c = np.array(out["colors"], dtype=np.float64) / 255.0
    same_p = got_p.shape == pts[valid].shape and np.allclose(got_p, pts[valid], atol=1e-6)
    same_c = got_c.shape == cols[valid].shape and np.allclose(got_c, cols[valid], atol=0.5 / 255)
    print(f"we read open3d's {name}: {out['width']}x{out['height']}, points equal: {same_p}, colours equal: {same_c}")
    ok &= same_p and same_c
print("ALL OK" if ok else "MISMATCH")
sys.exit(0 if ok else 1)

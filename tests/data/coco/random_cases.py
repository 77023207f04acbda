"""Random COCO bbox cases: `cargo xtask cocoeval` against pycocotools, all 12 numbers to the bit.

The fixed cases of make_cases.py are committed and tested by tests/oracle_coco.rs; this script
draws many more from the same generator, seeded (case k uses seed 1000 + k), with random
sizes, categories, crowd rates and duplicate rates, and in every second case scores rounded
to one decimal so that many detections tie (pycocotools' stable sort keeps file order on
ties; so must ours). Nothing is written into the repository: each case lives in a temporary
folder.

    python3 -m venv "$VENV"                 # VENV: any folder outside the repository
    "$VENV/bin/pip" install pycocotools==2.0.7 "numpy<2"
    cargo build --release -p xtask
    "$VENV/bin/python" tests/data/coco/random_cases.py [--cases 399] [--xtask target/release/xtask]

Prints one line per differing case and a summary; exits 1 if any number differs.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from make_cases import CATS3, NAMES, evaluate, make_case, write_json  # noqa: E402


def draw_case(k):
    """Case k's generator arguments and whether its scores tie."""
    rng = np.random.default_rng(1000 + k)
    n_cats = int(rng.integers(1, 4))
    categories = CATS3[:n_cats] + ([{"id": 99, "name": "never"}] if rng.random() < 0.3 else [])
    all_sizes = ("small", "medium", "large")
    sizes = tuple(s for s in all_sizes if rng.random() < 0.8) or all_sizes
    kw = dict(seed=int(rng.integers(1 << 31)), n_images=int(rng.integers(1, 30)),
              categories=categories, crowd_rate=float(rng.choice([0.0, 0.05, 0.25])),
              dets_per_gt=float(rng.uniform(0.3, 2.5)), fp_per_image=float(rng.uniform(0.0, 2.0)),
              sizes=sizes, dense_image=int(rng.integers(100, 130)) if rng.random() < 0.1 else None,
              gt_id_zero=bool(rng.random() < 0.1), area_scale=bool(rng.random() < 0.3))
    return kw, k % 2 == 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=399)
    ap.add_argument("--xtask", default=os.path.join("target", "release", "xtask"))
    args = ap.parse_args()
    compared, differing, tied_cases, worst = 0, 0, 0, 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.cases):
            kw, tie = draw_case(k)
            gt, dets = make_case(f"random-{k}", **kw)
            if not dets:
                continue  # pycocotools' loadRes refuses an empty results list
            compared += 1
            if tie:
                for d in dets:
                    d["score"] = round(d["score"], 1)
                if len({d["score"] for d in dets}) < len(dets):
                    tied_cases += 1
            write_json(os.path.join(tmp, "gt.json"), gt)
            write_json(os.path.join(tmp, "detections.json"), dets)
            want = evaluate(tmp)["metrics"]
            out = subprocess.run([args.xtask, "cocoeval", "--gt", os.path.join(tmp, "gt.json"),
                                  "--dets", os.path.join(tmp, "detections.json")],
                                 check=True, capture_output=True, text=True).stdout
            got = json.loads(out)
            bad = [n for n in NAMES if got[n] != want[n]]
            worst = max([worst] + [abs(got[n] - want[n]) for n in NAMES])
            if bad:
                differing += 1
                print(f"case {k} ({kw}): " + ", ".join(f"{n} {got[n]!r} vs {want[n]!r}" for n in bad))
    print(f"{compared} cases with detections of {args.cases} drawn ({tied_cases} with tied "
          f"scores): {compared - differing} bit-identical in all 12 numbers, {differing} differing (largest difference {worst:e})")
    sys.exit(1 if differing else 0)


if __name__ == "__main__":
    main()

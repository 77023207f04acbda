"""Times SciPy's linear_sum_assignment on the matrices the Rust benchmark wrote,
checks it finds the same optimal cost, and prints a table next to criterion's
numbers for the Rust solver and the association step.

usage: compare.py MATRICES_JSON CRITERION_DIR
Run it through run.sh, which runs the Rust benchmark first.
"""

import json
import pathlib
import sys
import time
import timeit

import numpy as np
import scipy
from scipy.optimize import linear_sum_assignment


def time_per_call(fn, min_total=1.0, repeats=15):
    """Median over `repeats` of the mean thread CPU time per call, seconds.

    CPU time, like the Rust side, because the machine is shared."""
    clock = time.thread_time
    number = 1
    while timeit.timeit(fn, number=number, timer=clock) < min_total / repeats:
        number *= 2
    return float(np.median(timeit.repeat(fn, number=number, repeat=repeats, timer=clock)) / number)


def criterion_median_ns(criterion_dir, name):
    path = pathlib.Path(criterion_dir) / name / "new" / "estimates.json"
    if not path.exists():
        return None
    return json.loads(path.read_text())["median"]["point_estimate"]


def main():
    matrices = json.loads(pathlib.Path(sys.argv[1]).read_text())
    criterion_dir = sys.argv[2]
    print(f"scipy {scipy.__version__}, numpy {np.__version__}, python {sys.version.split()[0]}")
    print()
    print("Thread CPU time per call, medians.")
    print()
    print("| problem | Rust (motdetr-geometry / lsap) | SciPy linear_sum_assignment | Rust / SciPy |")
    print("|---|---|---|---|")
    for key, m in matrices.items():
        cost = np.asarray(m["data"], dtype=np.float64).reshape(m["rows"], m["cols"])
        r, c = linear_sum_assignment(cost)
        total = cost[r, c].sum()
        if abs(total - m["optimal_cost"]) > 1e-9:
            sys.exit(f"{key}: SciPy cost {total} != Rust cost {m['optimal_cost']}")
        scipy_s = time_per_call(lambda: linear_sum_assignment(cost))
        rust_ns = criterion_median_ns(criterion_dir, f"lsap_{key}")
        rust = f"{rust_ns / 1e3:.1f} us" if rust_ns is not None else "n/a"
        ratio = f"{rust_ns / (scipy_s * 1e9):.2f}" if rust_ns is not None else "n/a"
        print(f"| {key} (same optimum {total:.6f}) | {rust} | {scipy_s * 1e6:.1f} us | {ratio} |")
    print()
    print("| association step, 500 tracks x 40 detections, 128-D | median |")
    print("|---|---|")
    for name in ["motdetr", "motdetr_ungated", "hybrid_gate_norm", "position3d"]:
        ns = criterion_median_ns(criterion_dir, f"association_step_{name}")
        print(f"| {name} | {ns / 1e3:.1f} us |" if ns is not None else f"| {name} | n/a |")


if __name__ == "__main__":
    main()

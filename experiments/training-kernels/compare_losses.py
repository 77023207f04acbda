#!/usr/bin/env python3
"""Compares the training losses of runs made by paths.sh (their log.csv files).

    python3 experiments/training-kernels/compare_losses.py runs/paths

Prints, for every run, the mean total loss over windows of iterations and its median step
time, and for each window the difference of every run from the first (kernels). The runs
differ in float rounding and in their dropout masks (the kernels draw hashed masks, Burn's
ops draw per element), so they are not expected to agree digit for digit: the noise to
compare against is the spread of the loss inside a window (its standard error).
Standard library only.
"""
import csv
import math
import os
import statistics
import sys


def read(path):
    with open(path, newline="") as f:
        return [row for row in csv.DictReader(f)]


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else "runs/paths"
    names = [n for n in ["kernels", "burn-ops", "ndarray"] if os.path.exists(os.path.join(root, n, "log.csv"))]
    runs = {n: read(os.path.join(root, n, "log.csv")) for n in names}
    longest = max(len(r) for r in runs.values())
    windows = [(0, 1), (0, 10)] + [(a, a + 50) for a in range(0, longest, 50)]
    print("| run | iterations | median s/step | " + " | ".join(f"loss {a}-{b - 1}" for a, b in windows) + " |")
    print("|---|---:|---:|" + "---:|" * len(windows))
    means = {}
    for n, rows in runs.items():
        cells = []
        for a, b in windows:
            vals = [float(r["total"]) for r in rows[a:b]]
            if len(vals) < b - a:
                cells.append("-")
                continue
            m = statistics.fmean(vals)
            se = statistics.stdev(vals) / math.sqrt(len(vals)) if len(vals) > 1 else 0.0
            means[(n, a, b)] = (m, se)
            cells.append(f"{m:.3f} ± {se:.3f}" if len(vals) > 1 else f"{m:.4f}")
        secs = statistics.median(float(r["seconds"]) for r in rows)
        print(f"| {n} | {len(rows)} | {secs:.3f} | " + " | ".join(cells) + " |")
    if "kernels" in runs:
        print()
        for n in names[1:]:
            for a, b in windows:
                if (n, a, b) in means and ("kernels", a, b) in means:
                    (m0, s0), (m1, s1) = means[("kernels", a, b)], means[(n, a, b)]
                    noise = math.hypot(s0, s1)
                    z = (m1 - m0) / noise if noise > 0 else float("nan")
                    print(f"{n} - kernels, iterations {a}-{b - 1}: {m1 - m0:+.4f} ({z:+.2f} standard errors)")


if __name__ == "__main__":
    main()

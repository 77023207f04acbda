#!/usr/bin/env python3
"""Table of bench.sh's raw lines: per case and thread count, the median over rounds of each
implementation's median step time (and the fastest run seen), and the ratios to PyTorch.

    python3 experiments/training-kernels/summary.py target/bench-training/raw.txt
"""
import collections
import re
import statistics
import sys

LINE = re.compile(
    r"round (\d+) threads (\d+) (flex kernels|flex burn-ops|torch) (\S+) train step .*?: "
    r"([\d.]+) ms \(min ([\d.]+) ms\)"
)


def main():
    med = collections.defaultdict(list)
    fastest = collections.defaultdict(lambda: float("inf"))
    for line in open(sys.argv[1]):
        m = LINE.search(line)
        if not m:
            continue
        _, threads, impl, case, median, low = m.groups()
        key = (case, int(threads), impl)
        med[key].append(float(median))
        fastest[key] = min(fastest[key], float(low))
    cases = sorted({(c, t) for c, t, _ in med}, key=lambda k: (k[0] != "paper-3d", k[0], k[1]))
    print("| case | threads | kernels ms | Burn ops ms | PyTorch ms | kernels / PyTorch | Burn ops / kernels | rounds |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for case, t in cases:
        get = lambda impl: statistics.median(med[(case, t, impl)]) if med[(case, t, impl)] else float("nan")
        k, b, p = get("flex kernels"), get("flex burn-ops"), get("torch")
        low = lambda impl: fastest[(case, t, impl)]
        n = len(med[(case, t, "flex kernels")])
        print(
            f"| {case} | {t} | {k:.0f} (min {low('flex kernels'):.0f}) | {b:.0f} (min {low('flex burn-ops'):.0f}) "
            f"| {p:.0f} (min {low('torch'):.0f}) | {k / p:.2f} | {b / k:.2f} | {n} |"
        )


if __name__ == "__main__":
    main()

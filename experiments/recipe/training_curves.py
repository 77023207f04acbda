#!/usr/bin/env python3
"""How training runs progressed, side by side, from their `epochs.csv` files.

For each run folder (an `xtask train --out` folder), at the iterations given: the epoch's
mean detection loss (`det`: DETR's matched class, L1 and GIoU terms) and the validation
mAP@0.5 after it, taken at the last epoch ending at or before that iteration; then the
best validation mAP@0.5 of the epochs up to the last iteration given. A run that has not
reached an iteration shows a dash there. Epochs after the last iteration given are not
read, so a run trained further gives the same table (the runs are deterministic).

Usage: training_curves.py ITER[,ITER...] RUN [RUN...] > curves.md
"""
import csv
import os
import sys


def epochs(run):
    path = os.path.join(run, "epochs.csv")
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        sys.exit(f"{path}: {e.strerror}")
    out = []
    for line, r in enumerate(rows, start=2):
        try:
            out.append((int(r["iteration"]), float(r["det"]), float(r["val_map50"])))
        except (KeyError, TypeError, ValueError):
            sys.exit(f"{path}, line {line}: needs numeric iteration, det and val_map50")
    return out


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__.strip().splitlines()[-1])
    try:
        marks = [int(i) for i in sys.argv[1].split(",")]
    except ValueError:
        sys.exit(f"iterations: {sys.argv[1]!r} is not a comma-separated list of integers")
    runs = [(run, epochs(run)) for run in sys.argv[2:]]
    head = ["run"] + [f"det / mAP@0.5 at {m:,}" for m in marks]
    head.append(f"best mAP@0.5 to {marks[-1]:,}")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for run, rows in runs:
        cells = [os.path.basename(os.path.normpath(run))]
        for m in marks:
            before = [r for r in rows if r[0] <= m]
            # Only where the run has gone on past the mark, so that a dash means "not yet".
            if before and rows[-1][0] >= m:
                _, det, val = before[-1]
                cells.append(f"{det:.2f} / {val:.3f}")
            else:
                cells.append("-")
        upto = [r[2] for r in rows if r[0] <= marks[-1]]
        reached = rows and rows[-1][0] >= marks[-1]
        cells.append(f"{max(upto):.3f}" if reached else "-")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Picks the best evaluation settings of a grid from the `table.csv` files `cargo xtask eval`
wrote (docs/RECIPE.md, section 3; used by evaluate.sh).

Usage: choose.py CANDIDATES ROWS METRIC {higher|lower} RECORD

CANDIDATES: a text file, one candidate per line: `FLAGS<TAB>DIR[,DIR...]`, the flags that
produced the eval output folders DIR (one per tuning set). ROWS: a regular expression on the
table's method names (e.g. `^MOT-DETR-`). METRIC: a table.csv column (HOTA, count_error).
The score of a candidate is the mean of METRIC over every matching row of every experiment in
its folders (rows without a value are skipped; a candidate missing a matching row anywhere is
refused, so that no candidate is scored on fewer rows than another). Appends the grid, sorted,
to RECORD (Markdown) and prints the winning FLAGS as the last line of stdout. Ties go to the
earlier line of CANDIDATES (list the default first).
"""

import csv
import math
import re
import sys
from pathlib import Path


def rows_of(folder: Path, pattern: re.Pattern, metric: str) -> list[tuple[str, str, float]]:
    table = folder / "table.csv"
    if not table.is_file():
        sys.exit(f"choose.py: {table} is missing (did that eval run fail?)")
    out = []
    with table.open(newline="") as f:
        reader = csv.DictReader(f)
        if metric not in (reader.fieldnames or []):
            sys.exit(f"choose.py: {table} has no column {metric!r}")
        for row in reader:
            if not pattern.search(row["method"]):
                continue
            text = row[metric].strip()
            if not text:
                continue
            value = float(text)
            if not math.isfinite(value):
                continue
            out.append((row["experiment"], row["method"], value))
    return out


def main() -> None:
    if len(sys.argv) != 6 or sys.argv[4] not in ("higher", "lower"):
        sys.exit(__doc__)
    candidates_file, rows, metric, better, record = sys.argv[1:]
    pattern = re.compile(rows)
    scored = []
    keys = None
    for n, line in enumerate(Path(candidates_file).read_text().splitlines(), 1):
        if not line.strip():
            continue
        if "\t" not in line:
            sys.exit(f"choose.py: {candidates_file}:{n}: expected FLAGS<TAB>DIRS")
        flags, dirs = line.split("\t", 1)
        values = []
        for d in dirs.split(","):
            values.extend(rows_of(Path(d), pattern, metric))
        if not values:
            sys.exit(f"choose.py: {candidates_file}:{n}: no row matches {rows!r} in {dirs}")
        these = sorted((e, m) for e, m, _ in values)
        if keys is None:
            keys = these
        elif these != keys:
            sys.exit(
                f"choose.py: {candidates_file}:{n}: rows {these} differ from the first "
                f"candidate's {keys}"
            )
        mean = sum(v for _, _, v in values) / len(values)
        scored.append((mean, n, flags.strip(), values))
    if not scored:
        sys.exit(f"choose.py: {candidates_file} lists no candidate")
    sign = -1.0 if better == "higher" else 1.0
    ranked = sorted(scored, key=lambda s: (sign * s[0], s[1]))
    with open(record, "a") as f:
        f.write(
            f"\n### {metric} ({better} is better), mean over rows matching `{rows}` "
            f"({len(keys)} rows per candidate)\n\n| rank | flags | {metric} |\n|---:|---|---:|\n"
        )
        for rank, (mean, _, flags, _) in enumerate(ranked, 1):
            f.write(f"| {rank} | `{flags or '(defaults)'}` | {mean:.4f} |\n")
    best = ranked[0]
    print(f"best of {len(ranked)}: {best[0]:.4f} {metric}", file=sys.stderr)
    print(best[2])


if __name__ == "__main__":
    main()

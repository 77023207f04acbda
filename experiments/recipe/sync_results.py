"""Copies the committed result tables into docs/RESULTS.md, so the document shows exactly
the files `evaluate.sh` (and `table2.sh`, `ablations.sh`) wrote.

Every line of RESULTS.md that names a result file and ends with a colon, such as

    `experiments/recipe/results/synthetic-tuned/table.md`:

is followed by that file's table: the Markdown table right after the line (its contiguous
`|` lines, after at most one blank line) is replaced by the file's. A named file that is
missing is an error (exit 1), so a stale reference cannot go unnoticed; `--check` changes
nothing and exits 1 when the document differs from the files.

Usage (repository root): python3 experiments/recipe/sync_results.py [--check] [DOC]
"""
import re
import sys

MARKER = re.compile(r"^`(experiments/recipe/results/[^`]+\.md)`.*:\s*$")


def table_lines(path):
    with open(path) as f:
        return [line.rstrip("\n") for line in f if line.startswith("|")]


def sync(lines):
    out, i, missing = [], 0, []
    while i < len(lines):
        line = lines[i]
        out.append(line)
        i += 1
        m = MARKER.match(line)
        if not m:
            continue
        try:
            table = table_lines(m.group(1))
        except OSError as e:
            missing.append(f"{m.group(1)}: {e.strerror}")
            continue
        if i < len(lines) and lines[i] == "":
            out.append("")
            i += 1
        while i < len(lines) and lines[i].startswith("|"):
            i += 1
        out.extend(table)
    return out, missing


def main():
    args = [a for a in sys.argv[1:] if a != "--check"]
    check = "--check" in sys.argv[1:]
    doc = args[0] if args else "docs/RESULTS.md"
    with open(doc) as f:
        lines = f.read().split("\n")
    new, missing = sync(lines)
    for m in missing:
        print(f"{doc}: names a missing result file: {m}", file=sys.stderr)
    if missing:
        sys.exit(1)
    if check:
        if new != lines:
            print(f"{doc} differs from the result files: run {sys.argv[0]}", file=sys.stderr)
            sys.exit(1)
        print(f"{doc}: every named table equals its file")
        return
    with open(doc + ".tmp", "w") as f:
        f.write("\n".join(new))
    import os

    os.replace(doc + ".tmp", doc)
    print(f"{doc}: tables copied from their files")


if __name__ == "__main__":
    main()

#!/usr/bin/env bash
# Is FairMOT's low row its tracker's doing, and is the tracker faithful? (docs/RESULTS.md,
# "FairMOT's tracker on views far apart"). On the real test plants at the paper's settings:
# * how far a fruit moves between consecutive frames of the drawn sequences
#   (experiments/recipe/consecutive_views.py, on evaluate.sh's test/real output);
# * JDE on true detections (`gt-detections --network fairmot`: true boxes, one-hot identity
#   embeddings) and on FairMOT's own detections, with FairMOT's published rules and with
#   each of its two video rules lifted (`--jde-activate-at-birth`: report a track from its
#   first detection; `--jde-motion appearance-only`: no box motion gate), then both.
# Writes experiments/recipe/results/jde-check/{views.md,table.md}. Takes a few seconds
# (the detections are evaluate.sh's cached files).
# Usage (repository root, after evaluate.sh): experiments/recipe/jde_check.sh [EVAL_OUT] [WORK]
set -euo pipefail
eval_out=${1:-runs/recipe-eval}
work=${2:-runs/jde-check}
here=$(cd "$(dirname "$0")" && pwd)
X=target/release/xtask
res=$here/results/jde-check
real=$eval_out/test/real
fm=$real/detections/fairmot-tiny.json
[ -f "$fm" ] || { echo "$fm missing: run experiments/recipe/evaluate.sh first" >&2; exit 1; }
cargo build --release -p xtask
mkdir -p "$work" "$res"
python3 "$here/consecutive_views.py" "$real" data/real-test > "$res/views.md.tmp"
mv "$res/views.md.tmp" "$res/views.md"
[ -f "$work/gt-real.json" ] || $X gt-detections --data data/real-test --network fairmot \
  --label true-detections --out "$work/gt-real.json"
rt="--data data/real-test --experiment all --reps 5 --len 100 --seed 0"
variants=(
  "published|"
  "first detection reported|--jde-activate-at-birth"
  "no motion gate|--jde-motion appearance-only"
  "both lifted|--jde-activate-at-birth --jde-motion appearance-only"
)
table=$res/table.md.tmp
{
  echo "| detections | JDE rules | experiment | HOTA | LocA | DetA | AssA | MOTA | IDSW |"
  echo "|---|---|---|---:|---:|---:|---:|---:|---:|"
} > "$table"
for dets in "$work/gt-real.json" "$fm"; do
  for v in "${variants[@]}"; do
    name=${v%%|*} flags=${v#*|}
    out=$work/$(basename "$dets" .json)-${name// /-}
    # shellcheck disable=SC2086 # the flag lists are word lists
    [ -f "$out/table.csv" ] || $X eval --detections "$dets" $rt $flags --out "$out" > "$out.log"
    python3 - "$out/table.csv" "$name" >> "$table" <<'EOF'
import csv, sys
for r in csv.DictReader(open(sys.argv[1])):
    m = r["method"]
    label = "true" if "true-detections" in m else m.removeprefix("FairMOT (").rstrip(")")
    cells = [f"{float(r[k]):.2f}" for k in ("HOTA", "LocA", "DetA", "AssA", "MOTA")]
    print(f"| {label} | {sys.argv[2]} | {r['experiment']} | " + " | ".join(cells)
          + f" | {float(r['IDSW']):.1f} |")
EOF
  done
done
mv "$table" "$res/table.md"
cat "$res/views.md" "$res/table.md"

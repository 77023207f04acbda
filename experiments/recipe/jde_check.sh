#!/usr/bin/env bash
# Is FairMOT's low row its tracker's doing, and is the tracker faithful? (docs/RESULTS.md,
# "FairMOT's tracker on views far apart"). On two sets of robot-grid test plants:
# * the recipe's (data/real-test: 0.5 m x 1.7 m grids, evaluate.sh's test/real output);
# * a dense grid of the same four plants (same seed, so the same plants and azimuths), each
#   distance's 300 views in a 15 cm x 15 cm square around the median fruit height, so that
#   100 sorted views step about a centimetre and a half, as in a video (generated, detected by
#   the three networks and scored at the paper's settings here when missing:
#   data/real-test-dense, OUT/test/real-dense; its Table 3 is copied to dense-table.md);
# it measures how far a fruit moves between consecutive frames of the drawn sequences
# (consecutive_views.py) and runs JDE on true detections (`gt-detections --network fairmot`:
# true boxes, one-hot identity embeddings) and on FairMOT's own, with FairMOT's published
# rules and with each of its two video rules lifted (`--jde-activate-at-birth`: report a track
# from its first detection; `--jde-motion appearance-only`: no box motion gate), then both.
# Writes experiments/recipe/results/jde-check/{views.md,table.md,dense-table.md}. The
# dense set's generation and detection take about 6 minutes on the 2-core machine; the rest
# reuses the detections and takes seconds.
# Usage (repository root, after evaluate.sh): experiments/recipe/jde_check.sh [RUNS] [OUT] [WORK]
set -euo pipefail
runs=${1:-runs/recipe}
eval_out=${2:-runs/recipe-eval}
work=${3:-runs/jde-check}
here=$(cd "$(dirname "$0")" && pwd)
X=target/release/xtask
res=$here/results/jde-check
[ -f "$eval_out/test/real/detections/fairmot-tiny.json" ] \
  || { echo "$eval_out/test/real: no FairMOT detections; run experiments/recipe/evaluate.sh first" >&2; exit 1; }
cargo build --release -p xtask
mkdir -p "$work" "$res"
rt="--experiment all --reps 5 --len 100 --seed 0"
dense=data/real-test-dense
[ -f "$dense/dataset.json" ] || $X generate --plants 4 --views 600 --out "$dense" --seed 102 \
  --camera robot --width 480 --height 270 --test-plants 4 --no-pcd --frame plant \
  --grid-lateral -0.075,0.075 --grid-height 0.8,0.95
# shellcheck disable=SC2086 # the flag lists are word lists
[ -f "$eval_out/test/real-dense/table.csv" ] || $X eval \
  --model "$runs/tiny-3d,$runs/tiny-2d,$runs/fairmot-tiny" --data "$dense" $rt \
  --out "$eval_out/test/real-dense" > "$eval_out/test/real-dense.log"
cp "$eval_out/test/real-dense/table.md" "$res/dense-table.md"

variants=(
  "published|"
  "first detection reported|--jde-activate-at-birth"
  "no motion gate|--jde-motion appearance-only"
  "both lifted|--jde-activate-at-birth --jde-motion appearance-only"
)
views=$res/views.md.tmp
table=$res/table.md.tmp
: > "$views"
{
  echo "| grid | detections | JDE rules | experiment | HOTA | LocA | DetA | AssA | MOTA | IDSW |"
  echo "|---|---|---|---|---:|---:|---:|---:|---:|---:|"
} > "$table"
for grid in recipe dense; do
  if [ "$grid" = recipe ]; then data=data/real-test out=$eval_out/test/real; else data=$dense out=$eval_out/test/real-dense; fi
  python3 "$here/consecutive_views.py" "$out" "$data" | sed "s/^|/| $grid |/; 1s/^| $grid |/| grid |/; 2s/^| $grid |/|---|/" >> "$views"
  gt=$work/gt-$grid.json
  [ -f "$gt" ] || $X gt-detections --data "$data" --network fairmot --label true-detections --out "$gt"
  for dets in "$gt" "$out/detections/fairmot-tiny.json"; do
    for v in "${variants[@]}"; do
      name=${v%%|*} flags=${v#*|}
      o=$work/$grid-$(basename "$dets" .json)-${name// /-}
      # shellcheck disable=SC2086 # the flag lists are word lists
      [ -f "$o/table.csv" ] || $X eval --detections "$dets" --data "$data" $rt $flags --out "$o" > "$o.log"
      python3 - "$o/table.csv" "$grid" "$name" >> "$table" <<'EOF'
import csv, sys
for r in csv.DictReader(open(sys.argv[1])):
    m = r["method"]
    label = "true" if "true-detections" in m else m.removeprefix("FairMOT (").rstrip(")")
    cells = [f"{float(r[k]):.2f}" for k in ("HOTA", "LocA", "DetA", "AssA", "MOTA")]
    print(f"| {sys.argv[2]} | {label} | {sys.argv[3]} | {r['experiment']} | "
          + " | ".join(cells) + f" | {float(r['IDSW']):.1f} |")
EOF
    done
  done
done
# One header for the two grids' view tables.
awk 'NR <= 2 || !/^\|( grid |---)/' "$views" > "$res/views.md"
rm "$views"
mv "$table" "$res/table.md"
cat "$res/views.md" "$res/table.md" "$res/dense-table.md"

#!/usr/bin/env bash
# The CPU recipe's evaluation (docs/RECIPE.md, section 3) as one script: every evaluation
# setting chosen on the tuning plants (never the test ones) by choose.py, stage by stage, then
# the test tables (Table 3 with the paper's settings and with the chosen ones, the oracle rows
# with true detections, Table 6 through the network) and the demo's settings file.
#
# Usage (repository root, after experiments/recipe/train.sh):
#   experiments/recipe/evaluate.sh [RUNS] [OUT]      # RUNS holds tiny-3d/ and tiny-2d/
# Writes OUT (default runs/recipe-eval): tune/, test/, tuning.md (every grid, ranked),
# chosen-synthetic.flags / chosen-real.flags (the chosen settings, one line of `eval` flags)
# and eval-settings.json (for assets/tiny-3d/). Then copies the small files a reader needs
# (tables, eval.json, tuning.md, flags) to experiments/recipe/results/.
# Stages: 1. --min-score x --cosine-gate (MOT-DETR rows), 2. the 3D filter, centre shift and
# Hybrid gate (Hybrid + 3D position rows), 3. --positions (same rows), 4. --boxes depth and its
# settings (Hybrid row, tiny-3d only), 5. --map-min-hits per tuning set (count error).
set -euo pipefail
runs=${1:-runs/recipe}
out=${2:-runs/recipe-eval}
here=$(cd "$(dirname "$0")" && pwd)
X=target/release/xtask
cargo build --release -p xtask
mkdir -p "$out/tune" "$out/test"
record=$out/tuning.md
echo "# Evaluation settings chosen on the tuning plants ($runs)" > "$record"

# Test and tuning plants (docs/RECIPE.md, section 1), generated when missing. Each test pool
# holds several times the sequence length, so that every repetition is a fresh draw: 500
# random views per synthetic plant, 300 robot-grid views per plant and distance (600 per
# plant), for 100-view sequences. The tuning pools hold one sequence's worth (100 per
# synthetic plant and per plant and distance): the choices need the sequence length, not
# fresh draws.
# `--frame plant`: the robot grids in the plant frame with the synthetic limits, as the
# committed checkpoints were trained and scored (before per-source frames; generate's default
# now writes robot grids in the robot-base frame with the real limits, the paper's protocol).
gen() { [ -f "data/$1/dataset.json" ] || nice -n 5 $X generate --plants 4 --views "$2" \
  --out "data/$1" --seed "$3" --camera "$4" --width 480 --height 270 --test-plants 4 --no-pcd \
  --frame plant; }
gen synth-test 500 101 random; gen real-test 600 102 robot
gen synth-tune 100 103 random; gen real-tune 200 104 robot

synth="--data data/synth-tune --experiment synthetic-random --reps 5 --len 100 --seed 0"
real="--data data/real-tune --experiment all --reps 5 --len 100 --seed 0"
M=$runs/tiny-3d,$runs/tiny-2d
if [ ! -f "$out/tune/synth-0/table.csv" ]; then
  $X eval --model "$M" $synth --out "$out/tune/synth-0" > "$out/tune/synth-0.log"
fi
if [ ! -f "$out/tune/real-0/table.csv" ]; then
  $X eval --model "$M" $real --out "$out/tune/real-0" > "$out/tune/real-0.log"
fi
ds=$out/tune/synth-0/detections
dr=$out/tune/real-0/detections
both_s="$ds/tiny-3d.json,$ds/tiny-2d.json"
both_r="$dr/tiny-3d.json,$dr/tiny-2d.json"

# grid STAGE ROWS METRIC BETTER SETS FLAGS...: evaluates every FLAGS candidate on the tuning
# sets (SETS: both = synthetic and real, synth, real; the two run side by side), prints the
# best. An output folder already holding table.csv is reused, so a rerun resumes.
grid() {
  local stage=$1 rows=$2 metric=$3 better=$4 sets=$5; shift 5
  local cands=$out/tune/$stage.candidates i=0
  : > "$cands"
  for flags in "$@"; do
    i=$((i + 1))
    local dirs=() s=$out/tune/$stage-$i-synth r=$out/tune/$stage-$i-real
    if [ "$sets" != real ]; then
      dirs+=("$s")
      [ -f "$s/table.csv" ] || $X eval --detections "${dets_s:-$both_s}" $synth --out "$s" $flags \
        > "$s.log" 2>&1 &
    fi
    if [ "$sets" != synth ]; then
      dirs+=("$r")
      [ -f "$r/table.csv" ] || $X eval --detections "${dets_r:-$both_r}" $real --out "$r" $flags \
        > "$r.log" 2>&1 &
    fi
    wait
    printf '%s\t%s\n' "$flags" "$(IFS=,; echo "${dirs[*]}")" >> "$cands"
  done
  echo -e "\n## Stage $stage" >> "$record"
  python3 "$here/choose.py" "$cands" "$rows" "$metric" "$better" "$record" | tail -1
}

# 1. Which detections reach the trackers, and MOT-DETR's appearance gate (the paper: 0, 0.8).
c=("--min-score 0 --cosine-gate 0.8")
for s in 0 0.8 0.9 0.95; do for g in 0.1 0.2 0.3 0.5 0.8; do
  [ "$s $g" = "0 0.8" ] || c+=("--min-score $s --cosine-gate $g")
done; done
one=$(grid 1-score-gate '^MOT-DETR-' HOTA higher both "${c[@]}")
echo "stage 1: $one"

# 2. The position trackers: the 3D filter (R = P0, no process noise: the scene is static),
# the shift from the visible surface to the fruit's centre, the Hybrid's own cosine gate.
c=("$one")
for r in 0.001 0.0003 0.0001; do for sh in 0 1; do for h in 0.3 0.8; do
  c+=("$one --hybrid-cosine-gate $h --initial-variance $r --measurement-variance $r \
--process-variance 0 --hybrid-normalise gate --centre-shift $sh")
done; done; done
two=$(grid 2-filter '^(Hybrid|3D position) \(' HOTA higher both "${c[@]}")
echo "stage 2: $two"

# 3. Where a box's 3D position comes from: the files' (the authors' mean of the box's central
# half), the median of the same pixels, or a fitted sphere's centre (a centre: no shift).
base=$(sed -E 's/ --centre-shift [0-9.]+//' <<< "$two")
shift_of=$(grep -oE -- '--centre-shift [0-9.]+' <<< "$two" || true)
three=$(grid 3-positions '^(Hybrid|3D position) \(' HOTA higher both "$two" \
  "$base ${shift_of:---centre-shift 0} --positions median" "$base --centre-shift 0 --positions sphere")
echo "stage 3: $three"

# 4. Each 3D box tightened to the fruit the depth shows in it (tiny-3d's detections; a 2D
# model's boxes are kept anyway). Needs recomputed positions: `file` becomes `mean`, the
# same rule on the new boxes.
with_pos=$three
grep -q -- '--positions' <<< "$three" || with_pos="$three --positions mean"
c=("$three")
for k in 1.2 1.25 1.3; do for g in 1.1 1.2; do
  c+=("$with_pos --boxes depth --box-radius-factor $k --box-window-growth $g --box-min-iou 0.3")
done; done
four=$(dets_s=$ds/tiny-3d.json dets_r=$dr/tiny-3d.json grid 4-boxes '^Hybrid \(' HOTA higher both "${c[@]}")
echo "stage 4: $four"

# 5. The map columns only: the detections a map object needs to count; it depends on the
# sequence length, so each tuning set gets its own.
c=(); for n in 1 2 3 5 8 10 12 16; do c+=("$four --map-min-hits $n"); done
five_s=$(grid 5-map-synth '.' count_error lower synth "${c[@]}")
five_r=$(grid 5-map-real '.' count_error lower real "${c[@]}")
echo "stage 5: $five_s | $five_r"
echo "$five_s" > "$out/chosen-synthetic.flags"
echo "$five_r" > "$out/chosen-real.flags"

# The test plants: the paper's settings (detecting once), the chosen ones, Table 6 through the
# network at the chosen settings, and the trackers on true detections. FairMOT's run
# (experiments/recipe/fairmot.sh) joins the tables at the paper's settings once it has done its
# schedule, and gets its own Table 6 at those settings; not the settings chosen on the
# MOT-DETRs' detections (their floor of 0.9 on the score would drop most of FairMOT's, whose
# heatmap peaks it keeps from 0.4). A table made for other models is made again (`eval`
# updates its own output folder and reuses the detections files in it, so only the new
# model's views are detected).
# shellcheck source=lib.sh
source "$here/lib.sh"
T=$M
F=
if [ "$(done_steps "$runs/fairmot-tiny")" -ge 36000 ]; then
  F=$runs/fairmot-tiny
  T=$M,$F
fi
# stale DIR FILE MODELS: true when DIR must be made (again): it lacks FILE, or it was made for
# other models than MODELS (DIR.models records them; without it, DIR is remade).
stale() {
  if [ -f "$1/$2" ] && [ "$(cat "$1.models" 2>/dev/null)" = "$3" ]; then return 1; fi
  rm -f "$1/$2"
  echo "$3" > "$1.models"
}
# detections DIR MODELS: the detections files DIR's `eval --model` wrote for MODELS.
detections() {
  local r files=""
  for r in ${2//,/ }; do files=${files:+$files,}$1/detections/$(basename "$r").json; done
  echo "$files"
}
st="--data data/synth-test --experiment synthetic-random --reps 5 --len 100 --seed 0"
rt="--data data/real-test --experiment all --reps 5 --len 100 --seed 0"
t=$out/test
stale "$t/synthetic" table.csv "$T" && $X eval --model "$T" $st --out "$t/synthetic" > "$t/synthetic.log"
stale "$t/real" table.csv "$T" && $X eval --model "$T" $rt --out "$t/real" > "$t/real.log"
stale "$t/synthetic-tuned" table.csv "$M" && $X eval --detections "$(detections "$t/synthetic" "$M")" \
  $st --out "$t/synthetic-tuned" $five_s > "$t/synthetic-tuned.log"
stale "$t/real-tuned" table.csv "$M" && $X eval --detections "$(detections "$t/real" "$M")" $rt \
  --out "$t/real-tuned" $five_r > "$t/real-tuned.log"
# Pose noise through the network re-detects every view, which the depth box refinement and
# the recomputed positions do not support (they work on the files' boxes): Table 6 at the
# chosen settings without them (the files' positions).
nobox() { sed -E 's/ --boxes depth( --box-[a-z-]+ [0-9.]+)*//; s/ --positions [a-z]+//' <<< "$1"; }
N=$runs/tiny-3d
stale "$t/noise-synthetic" pose_noise.csv "$N" && $X eval --model "$N" $st \
  --pose-noise 0.001,0.01,0.05 --out "$t/noise-synthetic" $(nobox "$five_s") > "$t/noise-synthetic.log"
stale "$t/noise-real" pose_noise.csv "$N" && $X eval --model "$N" \
  --data data/real-test --experiment real-random --reps 5 --len 100 --seed 0 \
  --pose-noise 0.001,0.01,0.05 --out "$t/noise-real" $(nobox "$five_r") > "$t/noise-real.log"
if [ -n "$F" ]; then
  stale "$t/noise-synthetic-fairmot" pose_noise.csv "$F" && $X eval --model "$F" $st \
    --pose-noise 0.001,0.01,0.05 --out "$t/noise-synthetic-fairmot" > "$t/noise-synthetic-fairmot.log"
  stale "$t/noise-real-fairmot" pose_noise.csv "$F" && $X eval --model "$F" \
    --data data/real-test --experiment real-random --reps 5 --len 100 --seed 0 \
    --pose-noise 0.001,0.01,0.05 --out "$t/noise-real-fairmot" > "$t/noise-real-fairmot.log"
fi
mkdir -p "$out/gt"
[ -f "$out/gt/synth-test.json" ] || $X gt-detections --data data/synth-test --out "$out/gt/synth-test.json"
[ -f "$t/gt-synthetic/table.csv" ] || $X eval --detections "$out/gt/synth-test.json" $st \
  --out "$t/gt-synthetic" > "$t/gt-synthetic.log"

# How well the embeddings separate identities (FINDINGS.md, "What limits the score").
[ -f "$out/embedding-check.txt" ] || $X embedding-check --detections "$ds/tiny-3d.json" \
  --data data/synth-tune > "$out/embedding-check.txt"

# The demo's settings: the synthetic tuning set's choice (the demo tracks one 100-view
# Synthetic-Random sequence), as `eval` flags.
python3 - "$five_s" "$out/eval-settings.json" <<'EOF'
import json, sys
flags, path = sys.argv[1], sys.argv[2]
json.dump({"eval_flags": flags.split(),
           "chosen_by": "experiments/recipe/evaluate.sh on data/synth-tune (docs/RECIPE.md)"},
          open(path, "w"), indent=2)
open(path, "a").write("\n")
EOF

# What a reader needs, committed: tables and settings, not tracker files or detections.
res=$here/results
mkdir -p "$res"
cp "$record" "$out/chosen-synthetic.flags" "$out/chosen-real.flags" "$out/embedding-check.txt" \
  "$out/eval-settings.json" "$res/"
for d in synthetic real synthetic-tuned real-tuned noise-synthetic noise-real \
  noise-synthetic-fairmot noise-real-fairmot gt-synthetic; do
  [ -d "$t/$d" ] || continue
  mkdir -p "$res/$d"
  for f in table.md table.csv eval.json pose_noise.md pose_noise.csv; do
    [ -f "$t/$d/$f" ] && cp "$t/$d/$f" "$res/$d/"
  done
done
echo "done: $res"

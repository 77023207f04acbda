#!/usr/bin/env bash
# Times our tracking evaluation against TrackEval and motrics on the same files,
# checks that the numbers agree, and prints a table.
#
#   PYTHON=$VENV/bin/python crates/metrics/benches/peers/compare.sh [DATA_DIR]
#
# DATA_DIR (default target/motdetr-mot-bench) receives the seeded benchmark dataset
# (50 sequences x 1000 frames x 40 objects, TrackEval's MOTChallenge layout) if
# it has none yet. PYTHON (default: python3 on PATH) must have `trackeval` and `motrics`
# installed (`python3 -m venv "$VENV" && "$VENV/bin/pip" install trackeval motrics`, with
# VENV any folder outside the repository).
# REPEAT (default 3) runs of each Rust configuration; the Python peers run once
# (TrackEval takes about a minute). Every tool reads all files, evaluates every
# sequence and combines them inside its timed region.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
python="${PYTHON:-python3}"
repeat="${REPEAT:-3}"
target="${CARGO_TARGET_DIR:-$root/target}"
data="${1:-$target/motdetr-mot-bench}"

cd "$root"
cargo build --release -q -p motdetr-metrics --example mot_bench
bin="$target/release/examples/mot_bench"
mkdir -p "$data"
if [ ! -d "$data/gt" ]; then
    "$bin" generate "$data"
fi

echo "machine: $(nproc) cores; $(uname -sr)" >&2
echo "running: ours (all cores), ours (1 thread), TrackEval, motrics" >&2
"$bin" eval "$data" --repeat "$repeat" --json "$data/ours.json" > "$data/timing_ours.json"
RAYON_NUM_THREADS=1 "$bin" eval "$data" --repeat "$repeat" > "$data/timing_ours_1t.json"
"$python" "$here/trackeval_driver.py" "$data" --json "$data/trackeval.json" > "$data/timing_trackeval.json"
"$python" "$here/motrics_driver.py" "$data" --json "$data/motrics.json" > "$data/timing_motrics.json"

echo "--- ours vs TrackEval (every combined and per-sequence value):"
python3 "$here/compare_json.py" "$data/ours.json" "$data/trackeval.json" || status=1
echo "--- ours vs motrics (the values motrics reports; informative):"
python3 "$here/compare_json.py" "$data/ours.json" "$data/motrics.json" || true

python3 - "$data" <<'EOF'
import json, sys
d = sys.argv[1]
rows = [("motdetr-metrics", "timing_ours.json"), ("motdetr-metrics, 1 thread", "timing_ours_1t.json"),
        ("TrackEval (1 process)", "timing_trackeval.json"), ("motrics (1 process)", "timing_motrics.json")]
t = {name: json.load(open(f"{d}/{f}")) for name, f in rows}
te = t["TrackEval (1 process)"]
te_wall, te_cpu = te["best_s"], min(te["cpu_times_s"])
print(f"\n{'tool':<28} {'threads':>7} {'wall best s':>11} {'CPU s':>8} {'x TrackEval wall':>17} {'x TrackEval CPU':>16}")
for name, _ in rows:
    r = t[name]
    threads = r.get("threads", r.get("processes", 1))
    cpu = min(r["cpu_times_s"]) if r.get("cpu_times_s") else float("nan")
    print(f"{name:<28} {threads:>7} {r['best_s']:>11.3f} {cpu:>8.2f} {te_wall / r['best_s']:>17.1f} {te_cpu / cpu:>16.1f}")
m = t["motrics (1 process)"]
print(f"(motrics: {min(m['evaluate_only_s']):.3f} s of its wall time inside motrics.evaluate, the rest in its Python loader)")
EOF
exit "${status:-0}"

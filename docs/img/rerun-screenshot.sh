#!/usr/bin/env bash
# Makes docs/img/rerun-demo.png: the demo's Rerun recording in the Rerun viewer, headless.
#
# Needs the viewer of the SDK version the project writes (pip install rerun-sdk==0.36.*, which
# brings the `rerun` binary and Pillow), Xvfb (apt-get install xvfb) and a Vulkan driver; on a
# machine without a GPU, Mesa's software one (lavapipe, mesa-vulkan-drivers). The viewer
# writes the screenshot with --screenshot-to once the recording is loaded and then quits
# (0.36.3 panics while quitting, after the file is written: the exit status is not trusted,
# the file is). The PNG is then halved (the viewer renders at twice the window size) and
# quantised to stay well under 1 MB.
#
# Usage: docs/img/rerun-screenshot.sh [RECORDING.rrd]
#   without an argument it first makes the demo's recording (demo.rrd in a temporary folder).
set -euo pipefail
cd "$(dirname "$0")/../.."
RERUN=${RERUN:-rerun}
PYTHON=${PYTHON:-python3}
out=docs/img/rerun-demo.png
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

rrd=${1:-}
if [ -z "$rrd" ]; then
    rrd=$tmp/demo.rrd
    cargo run --release -p xtask --features rerun -- demo --out "$tmp/demo-out" --rerun "$rrd"
fi

export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$tmp}
"$RERUN" analytics disable >/dev/null 2>&1 || true
# A fresh port: another viewer on the default one would get the recording instead.
xvfb-run -a -s "-screen 0 1920x1200x24" \
    "$RERUN" "$rrd" --port 9877 --hide-welcome-screen --window-size 1600x1000 \
    --screenshot-to "$tmp/shot.png" >"$tmp/viewer.log" 2>&1 || true
if [ ! -s "$tmp/shot.png" ]; then
    echo "rerun-screenshot: the viewer wrote no screenshot; its log:" >&2
    tail -n 30 "$tmp/viewer.log" >&2
    exit 1
fi
"$PYTHON" - "$tmp/shot.png" "$out" <<'EOF'
import sys
from PIL import Image
img = Image.open(sys.argv[1]).convert("RGB")
img = img.resize((img.width // 2, img.height // 2), Image.LANCZOS)
img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(sys.argv[2], optimize=True)
EOF
echo "wrote $out ($(du -k "$out" | cut -f1) KiB)"

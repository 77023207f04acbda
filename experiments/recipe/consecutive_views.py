#!/usr/bin/env python3
"""How far a fruit moves between consecutive frames of the drawn test sequences.

FairMOT's tracker assumes video: a new track is confirmed only by a detection in the next
frame that overlaps it (IoU >= 0.3), and its embedding match is gated by a box Kalman
filter whose noise is a few per cent of the box height. This measures, for each experiment
of an `xtask eval` output folder, on its ground truth (the TrackEval `gt/` folders the eval
wrote) and the dataset's camera poses:

* the share of true boxes whose fruit is seen again in the next frame;
* the IoU of a fruit's boxes in consecutive frames (median, share >= 0.3);
* the move of its box centre between them, in box diagonals and pixels (median);
* the camera's move between consecutive frames (m, median).

Usage: consecutive_views.py EVAL_OUT DATASET > table.md
"""
import glob
import json
import os
import statistics
import sys
from collections import defaultdict


def iou(a, b):
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    iw = max(0.0, min(ax + aw, bx + bw) - max(ax, bx))
    ih = max(0.0, min(ay + ah, by + bh) - max(ay, by))
    inter = iw * ih
    union = aw * ah + bw * bh - inter
    return inter / union if union > 0 else 0.0


def read_gt(path):
    """{track id: {frame: (x, y, w, h)}} of the scored rows of a TrackEval gt.txt."""
    tracks = defaultdict(dict)
    with open(path) as f:
        for n, line in enumerate(f, 1):
            p = line.strip().split(",")
            if len(p) < 7:
                sys.exit(f"{path}:{n}: expected at least 7 fields, got {len(p)}")
            if int(p[6]) == 0:
                continue
            tracks[int(p[1])][int(p[0])] = tuple(map(float, p[2:6]))
    return tracks


def camera_centre(dataset, view):
    path = os.path.join(dataset, "cameras", view + ".json")
    with open(path) as f:
        return json.load(f)["pose"]["translation"]


def experiment_rows(eval_out, dataset, experiment):
    boxes = seen_next = 0
    ious, ratios, pixels, steps = [], [], [], []
    reps = sorted(glob.glob(os.path.join(eval_out, f"{experiment}-r*")))
    for rep in reps:
        with open(os.path.join(rep, "sequences.json")) as f:
            draws = json.load(f)["sequences"]
        for seq in draws:
            frames = seq["frames"]
            for a, b in zip(frames, frames[1:]):
                ca, cb = camera_centre(dataset, a["view"]), camera_centre(dataset, b["view"])
                steps.append(sum((x - y) ** 2 for x, y in zip(ca, cb)) ** 0.5)
            tracks = read_gt(os.path.join(rep, "gt", seq["name"], "gt", "gt.txt"))
            for per_frame in tracks.values():
                for frame, a in per_frame.items():
                    boxes += 1
                    b = per_frame.get(frame + 1)
                    if b is None:
                        continue
                    seen_next += 1
                    ious.append(iou(a, b))
                    dx = (a[0] + a[2] / 2) - (b[0] + b[2] / 2)
                    dy = (a[1] + a[3] / 2) - (b[1] + b[3] / 2)
                    d = (dx * dx + dy * dy) ** 0.5
                    pixels.append(d)
                    ratios.append(d / (a[2] ** 2 + a[3] ** 2) ** 0.5)
    if not boxes:
        return None
    return {
        "experiment": experiment,
        "repetitions": len(reps),
        "boxes": boxes,
        "seen_next": seen_next / boxes,
        "iou_median": statistics.median(ious) if ious else float("nan"),
        "iou_at_least_0.3": sum(x >= 0.3 for x in ious) / len(ious) if ious else float("nan"),
        "move_diagonals": statistics.median(ratios) if ratios else float("nan"),
        "move_pixels": statistics.median(pixels) if pixels else float("nan"),
        "camera_step_m": statistics.median(steps),
    }


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    eval_out, dataset = sys.argv[1], sys.argv[2]
    rows = [r for e in ("real-sort", "real-random", "synthetic-random")
            if (r := experiment_rows(eval_out, dataset, e))]
    if not rows:
        sys.exit(f"{eval_out}: no <experiment>-r<k> folders with sequences.json")
    print("| experiment | true boxes | fruit seen in the next frame | IoU with its next box "
          "(median) | next box IoU >= 0.3 | box centre move (median, box diagonals) | "
          "(pixels) | camera move (median, m) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['experiment']} | {r['boxes']} | {r['seen_next']:.3f} | "
              f"{r['iou_median']:.3f} | {r['iou_at_least_0.3']:.4f} | "
              f"{r['move_diagonals']:.2f} | {r['move_pixels']:.1f} | "
              f"{r['camera_step_m']:.3f} |")


if __name__ == "__main__":
    main()

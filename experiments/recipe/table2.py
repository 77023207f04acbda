#!/usr/bin/env python3
"""Formats table2.sh's outputs as the paper's Table 2 (markdown). Standard library only.

    python3 experiments/recipe/table2.py OUT MODELS
"""
import json
import re
import sys


def speed(out, models, model, size):
    """Median forward milliseconds of `model` at `size` (WxH) from bench-model's lines."""
    name = re.escape(f"{models}/{model}/config.json")
    pattern = re.compile(rf"{name} forward {size} batch 1: ([0-9.]+) ms")
    with open(f"{out}/speed.txt") as f:
        for line in f:
            m = pattern.search(line)
            if m:
                return float(m.group(1))
    raise SystemExit(f"{out}/speed.txt: no forward {size} line for {model}")


def main():
    out, models = sys.argv[1], sys.argv[2]
    print("| model | # CNN | # transformer | # total | FPS 480x270 | FPS 960x540 "
          "| mAP real | mAP50 real | mAP syn | mAP50 syn |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for model, label in [("tiny-3d", "MOT-DETR-3D (tiny-3d)"), ("tiny-2d", "MOT-DETR-2D (tiny-2d)")]:
        with open(f"{out}/params-{model}.json") as f:
            p = json.load(f)
        fps = [1000.0 / speed(out, models, model, s) for s in ["480x270", "960x540"]]
        coco = {}
        for s in ["real-test", "synth-test"]:
            with open(f"{out}/{s}/{model}.coco.json") as f:
                coco[s] = json.load(f)
        m = lambda n: f"{n / 1e6:.2f} M"
        c = lambda v: f"{100 * v:.2f}"
        print(f"| {label} | {m(p['cnn'])} | {m(p['transformer'])} | {m(p['total'])} "
              f"| {fps[0]:.1f} | {fps[1]:.1f} "
              f"| {c(coco['real-test']['AP'])} | {c(coco['real-test']['AP50'])} "
              f"| {c(coco['synth-test']['AP'])} | {c(coco['synth-test']['AP50'])} |")


if __name__ == "__main__":
    main()

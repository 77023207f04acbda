#!/usr/bin/env python3
"""PyTorch peer of `cargo xtask bench-model`: the same paper-size networks, random weights, CPU.

    python3 -m venv "$VENV" && "$VENV/bin/pip" install torch safetensors numpy   # VENV: outside the repo
    "$VENV/bin/python" crates/model/peers/torch_forward.py [--threads 2]

Median and fastest of `--runs` runs (5) after `--warmup` warm-ups (2). The network is tests/data/make_reference.py's, at the
paper's sizes (ResNet34 x 2, C 128, 8 heads, FFN 2048, 6 + 6 layers, 30 queries).
"""
import argparse
import os
import statistics
import sys
import time

import torch
import torch.nn as nn

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data"))
import make_reference as ref  # noqa: E402



def resnet34():
    net = ref.TinyResNet(width=64)
    # TinyResNet has one block per stage; rebuild the stages with ResNet34's [3, 4, 6, 3].
    cin = 64
    for k, n in enumerate([3, 4, 6, 3]):
        w = 64 << k
        blocks = [ref.Basic(cin, w, 1 if k == 0 else 2)] + [ref.Basic(w, w, 1) for _ in range(n - 1)]
        setattr(net, f"layer{k + 1}", nn.Sequential(*blocks))
        cin = w
    return net


def paper(three_d):
    m = ref.TinyMotDetr(c=128, heads=8, ffn=2048, layers=6, queries=30, classes=1, ids=1000)
    m.rgb_backbone = resnet34()
    m.xyz_backbone = resnet34()
    m.rgb_proj = nn.Conv2d(512, 256 if not three_d else 128, 1)
    m.xyz_proj = nn.Conv2d(512, 128, 1)
    if not three_d:
        def fwd(rgb, xyz=None, m=m):
            f = m.rgb_proj(m.rgb_backbone(rgb))
            b, d, h, w = f.shape
            src = f.flatten(2).transpose(1, 2) + ref.sine_positions(h, w, d)
            hs = m.transformer(src, m.queries.unsqueeze(0).expand(b, -1, -1))
            return m.bbox(hs).sigmoid()
        m.forward = fwd
    return m.eval()


def time_runs(fn, warm=2, runs=5):
    """Median and fastest of `runs` timed calls, as text."""
    for _ in range(warm):
        fn()
    t = []
    for _ in range(runs):
        s = time.perf_counter()
        fn()
        t.append((time.perf_counter() - s) * 1e3)
    return f"{statistics.median(t):.1f} ms (min {min(t):.1f} ms)"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for name, three_d in [("paper-3d", True), ("paper-2d", False)]:
        m = paper(three_d)
        for h, w in [(256, 256), (540, 960)]:
            x = torch.rand(1, 3, h, w)
            with torch.no_grad():
                ms = time_runs(lambda: m(x, x), args.warmup, args.runs)
            print(f"torch {name} {w}x{h}: {ms}")

            def backbones(m=m, x=x, three_d=three_d):
                f = m.rgb_proj(m.rgb_backbone(x))
                if three_d:
                    f = torch.cat([f, m.xyz_proj(m.xyz_backbone(x))], 1)
                return f

            with torch.no_grad():
                ms = time_runs(backbones, args.warmup, args.runs)
            print(f"torch {name} backbones {w}x{h}: {ms}")


if __name__ == "__main__":
    main()

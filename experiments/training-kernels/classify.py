#!/usr/bin/env python3
"""Groups a `perf report --no-children --sort symbol --stdio` listing into op classes.

    python3 experiments/training-kernels/classify.py NAME perf-report.txt

Prints one markdown row: the share of each class (at least 1 %) among all samples, largest
first. Random draws cannot be told apart by symbol: with Burn's ops they are mostly dropout
masks, with the kernels only the model's set-up (random weights before the first step).
"""
import re
import sys

# First match wins; patterns are searched in the symbol name.
CLASSES = [
    ("random numbers (Burn's dropout masks; weight set-up)", r"ElementRandom|Distribution::sampler|chacha|RngExt::sample|TensorData::random|rand::"),
    ("GEMM (kernels + packing)", r"gemm_f32|gemm_common|gemm::"),
    ("input pipeline (PNG decoding, augmentation, batching)", r"fdeflate|png::|inflate|augment|input::|load_training_views|image::"),
    ("Winograd transforms", r"winograd"),
    ("im2col / col2im / padding", r"im2col|col2im|shifted_weight_grad|StepBy"),
    ("Burn conv kernels", r"conv3d|conv_transpose|conv2d|ops::conv"),
    ("dropout masks", r"apply_mask|dropout"),
    ("softmax / exp", r"softmax|expf|exp_"),
    ("memset / memmove (buffers, copies)", r"memset|memmove|memcpy|copy_2d"),
    ("kernel clearing fresh pages", r"clear_page"),
    ("allocator, page faults, scheduling", r"malloc|_int_free|cfree|unlink_chunk|page_fault|anonymous_page|folio|sched|spin|syscall|rcu|memcg|mm_fault|unmap|list_del|finish_task|futex"),
    ("fused epilogues, masks, AdamW (own)", r"motdetr_model"),
    ("Burn element-wise / reductions", r"burn_flex|macerator|burn_std|burn_backend"),
    ("rayon loops (inlined closures)", r"rayon"),
    ("closures inside Burn ops (call_mut)", r"FnMut|call_mut"),
]


def main():
    name, path = sys.argv[1], sys.argv[2]
    shares = {}
    for line in open(path):
        m = re.match(r"\s*([\d.]+)%\s+\[[.k]\]\s+(.*)", line)
        if not m:
            continue
        pct, sym = float(m.group(1)), m.group(2)
        cls = next((c for c, p in CLASSES if re.search(p, sym)), "other")
        shares[cls] = shares.get(cls, 0.0) + pct
    total = sum(shares.values()) or 1.0
    cells = ", ".join(
        f"{c} {100 * v / total:.0f} %"
        for c, v in sorted(shares.items(), key=lambda kv: -kv[1])
        if 100 * v / total >= 1.0
    )
    print(f"| {name} | {cells} |")


if __name__ == "__main__":
    main()

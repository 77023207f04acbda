#!/usr/bin/env python3
"""Times TrackEval (HOTA + CLEAR + Identity + Count) on a MOTChallenge folder.

Usage: trackeval_driver.py DATA [--json OUT] [--repeat N]

DATA holds `gt/<seq>/gt/gt.txt`, `gt/<seq>/seqinfo.ini` and `tracker/<seq>.txt`
(what `mot_bench generate` writes). Settings are the oracle's: MotChallenge2DBox,
BENCHMARK=CUSTOM, DO_PREPROC=False, IoU similarity, single process
(USE_PARALLEL=False). The timed region is `Evaluator.evaluate`, which reads
every file, evaluates every sequence and combines them; interpreter start-up
and imports are not timed.

Prints one JSON line: {"tool", "version", "times_s" (wall), "cpu_times_s"
(process CPU time), "best_s", "median_s"};
`--json` writes the COMBINED and per-sequence values under our metric names.
"""

import argparse
import configparser
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np

# Upstream TrackEval (commit 12c8791) still uses the aliases removed in NumPy
# 1.24; the PyPI fork is already fixed. Restore them rather than edit the package.
for _name, _type in (("float", float), ("int", int), ("bool", bool)):
    if _name not in np.__dict__:
        setattr(np, _name, _type)

import trackeval  # noqa: E402

INT_FIELDS = {
    "CLR_TP", "CLR_FN", "CLR_FP", "IDSW", "MT", "PT", "ML", "Frag", "CLR_Frames",
    "IDTP", "IDFN", "IDFP", "Dets", "GT_Dets", "IDs", "GT_IDs",
}
HOTA_ARRAYS = ["HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA"]


def flatten(res):
    """TrackEval's per-metric dicts -> one flat dict under the oracle's names."""
    out, per_alpha = {}, {}
    hota = res["HOTA"]
    owta_key = "OWTA" if "OWTA" in hota else "RHOTA"
    for k in HOTA_ARRAYS + [owta_key]:
        name = "OWTA" if k == owta_key else k
        out[name] = float(np.mean(hota[k]))
        per_alpha[name] = [float(v) for v in hota[k]]
    for k in ["HOTA_TP", "HOTA_FN", "HOTA_FP"]:
        per_alpha[k] = [int(v) for v in hota[k]]
    for k in ["HOTA(0)", "LocA(0)", "HOTALocA(0)"]:
        out[k] = float(hota[k])
    for metric in ("CLEAR", "Identity", "Count"):
        for k, v in res[metric].items():
            if k == "Frames":
                continue
            out[k] = int(v) if k in INT_FIELDS else float(v)
    for alias, k in (("TP", "CLR_TP"), ("FP", "CLR_FP"), ("FN", "CLR_FN")):
        out[alias] = out[k]
    return out, per_alpha


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--json")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()

    gt_root = os.path.join(args.data, "gt")
    tracker_root = os.path.join(args.data, "tracker")
    seqs = sorted(
        d for d in os.listdir(gt_root) if os.path.isfile(os.path.join(gt_root, d, "gt", "gt.txt"))
    )
    seq_info = {}
    for s in seqs:
        ini = configparser.ConfigParser()
        ini.read(os.path.join(gt_root, s, "seqinfo.ini"))
        seq_info[s] = int(ini["Sequence"]["seqLength"])

    eval_config = trackeval.Evaluator.get_default_eval_config()
    eval_config.update(
        USE_PARALLEL=False, PRINT_RESULTS=False, PRINT_CONFIG=False, TIME_PROGRESS=False,
        OUTPUT_SUMMARY=False, OUTPUT_DETAILED=False, PLOT_CURVES=False, LOG_ON_ERROR=None,
    )
    out_dir = tempfile.mkdtemp(prefix="trackeval-out-")
    dataset_config = trackeval.datasets.MotChallenge2DBox.get_default_dataset_config()
    dataset_config.update(
        GT_FOLDER=gt_root,
        TRACKERS_FOLDER=os.path.dirname(os.path.abspath(tracker_root)),
        TRACKERS_TO_EVAL=[os.path.basename(os.path.abspath(tracker_root))],
        TRACKER_SUB_FOLDER="",
        OUTPUT_FOLDER=out_dir,
        CLASSES_TO_EVAL=["pedestrian"],
        BENCHMARK="CUSTOM",
        SPLIT_TO_EVAL="train",
        SKIP_SPLIT_FOL=True,
        DO_PREPROC=False,
        PRINT_CONFIG=False,
        SEQ_INFO=seq_info,
        GT_LOC_FORMAT="{gt_folder}/{seq}/gt/gt.txt",
    )
    metric_config = {"THRESHOLD": 0.5, "PRINT_CONFIG": False}
    metrics = [
        trackeval.metrics.HOTA(),
        trackeval.metrics.CLEAR(metric_config),
        trackeval.metrics.Identity(metric_config),
    ]  # Evaluator.evaluate always adds Count()

    times, cpu_times, res = [], [], None
    for _ in range(max(1, args.repeat)):
        evaluator = trackeval.Evaluator(eval_config)
        dataset = trackeval.datasets.MotChallenge2DBox(dataset_config)
        sys.stdout, saved = open(os.devnull, "w"), sys.stdout  # TrackEval prints progress
        try:
            t0, c0 = time.perf_counter(), time.process_time()
            res, _ = evaluator.evaluate([dataset], metrics)
            times.append(time.perf_counter() - t0)
            cpu_times.append(time.process_time() - c0)
        finally:
            sys.stdout.close()
            sys.stdout = saved
    tracker_res = res["MotChallenge2DBox"][dataset_config["TRACKERS_TO_EVAL"][0]]
    if args.json:
        combined, combined_alpha = flatten(tracker_res["COMBINED_SEQ"]["pedestrian"])
        sequences = {}
        for s in seqs:
            m, pa = flatten(tracker_res[s]["pedestrian"])
            sequences[s] = {"metrics": m, "per_alpha": pa}
        with open(args.json, "w") as f:
            json.dump({"combined": combined, "per_alpha": combined_alpha, "sequences": sequences}, f)
    version = getattr(trackeval, "__version__", None)
    if version is None:
        from importlib.metadata import version as _v
        version = _v("trackeval")
    print(json.dumps({
        "tool": "trackeval", "version": version, "processes": 1, "sequences": len(seqs),
        "times_s": times, "cpu_times_s": cpu_times, "best_s": min(times), "median_s": statistics.median(times),
    }))


if __name__ == "__main__":
    main()

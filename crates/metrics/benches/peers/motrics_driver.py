#!/usr/bin/env python3
"""Times motrics (Rust core, Python API) on a MOTChallenge folder.

Usage: motrics_driver.py DATA [--json OUT] [--repeat N]

Same folder layout and conventions as trackeval_driver.py: GT rows with
conf == 0 dropped, no other preprocessing, frames 1..seqLength, IoU similarity,
threshold 0.5. motrics evaluates one sequence per call and has no
multi-sequence combination, so the COMBINED values are formed here with
TrackEval's `combine_sequences` formulas from the per-sequence outputs.

Timed (wall and CPU): the whole job (reading files with motrics' own
MOTChallenge loader + `motrics.evaluate` per sequence + combining), and,
separately, the `motrics.evaluate` calls alone. motrics runs single-threaded
per call; this driver is single-process. `--json` writes the values that
motrics reports, under our metric names, for compare_json.py.
"""

import argparse
import configparser
import json
import math
import os
import statistics
import time

import motrics
from motrics.motchallenge import load_motchallenge, load_motchallenge_gt


def load_sequence(gt_file, tracker_file, num_frames):
    gt = load_motchallenge_gt(gt_file)
    pred = load_motchallenge(tracker_file)
    gt_ids, gt_boxes, pr_ids, pr_boxes = [], [], [], []
    for t in range(1, num_frames + 1):
        ids, boxes, _classes, keep = gt.get(t, ([], [], [], []))
        gt_ids.append([i for i, k in zip(ids, keep) if k])
        gt_boxes.append([b for b, k in zip(boxes, keep) if k])
        p_ids, p_boxes = pred.get(t, ([], []))
        pr_ids.append(p_ids)
        pr_boxes.append(p_boxes)
    return gt_ids, gt_boxes, pr_ids, pr_boxes


def sequence_values(r):
    h, c, i = r.hota, r.clear, r.identity
    n = len(h.alphas)
    tp, fn, fp = h.hota_tp_alphas, h.hota_fn_alphas, h.hota_fp_alphas
    metrics = {
        "HOTA": h.hota, "DetA": h.deta, "AssA": h.assa, "LocA": h.loca,
        "MOTA": c.mota, "MOTP": c.motp, "MODA": c.moda, "sMOTA": c.smota, "MOTAL": c.motal,
        "CLR_Re": c.clr_re, "CLR_Pr": c.clr_pr,
        "CLR_TP": c.num_matches, "CLR_FN": c.num_misses, "CLR_FP": c.num_false_positives,
        "IDSW": c.num_switches, "MT": c.mt, "PT": c.pt, "ML": c.ml, "Frag": c.frag,
        "IDF1": i.idf1, "IDR": i.idr, "IDP": i.idp, "IDTP": i.idtp, "IDFN": i.idfn, "IDFP": i.idfp,
    }
    per_alpha = {
        "HOTA": list(h.hota_alphas), "DetA": list(h.deta_alphas), "AssA": list(h.assa_alphas),
        "LocA": list(h.loca_alphas), "AssRe": list(h.ass_re_alphas), "AssPr": list(h.ass_pr_alphas),
        "HOTA_TP": [int(v) for v in tp], "HOTA_FN": [int(v) for v in fn], "HOTA_FP": [int(v) for v in fp],
    }
    assert n == 19
    return metrics, per_alpha


def combine(results):
    """TrackEval's combine_sequences for HOTA, CLEAR and Identity."""
    n = 19
    tp = [sum(r.hota.hota_tp_alphas[a] for r in results) for a in range(n)]
    fn = [sum(r.hota.hota_fn_alphas[a] for r in results) for a in range(n)]
    fp = [sum(r.hota.hota_fp_alphas[a] for r in results) for a in range(n)]

    def weighted(field):
        return [sum(getattr(r.hota, field)[a] * r.hota.hota_tp_alphas[a] for r in results) / max(1.0, tp[a])
                for a in range(n)]

    ass_a, ass_re, ass_pr = weighted("assa_alphas"), weighted("ass_re_alphas"), weighted("ass_pr_alphas")
    loc_a = [max(1e-10, sum(r.hota.loca_alphas[a] * r.hota.hota_tp_alphas[a] for r in results))
             / max(1e-10, tp[a]) for a in range(n)]
    det_a = [tp[a] / max(1.0, tp[a] + fn[a] + fp[a]) for a in range(n)]
    hota = [math.sqrt(det_a[a] * ass_a[a]) for a in range(n)]
    ctp = sum(r.clear.num_matches for r in results)
    cfn = sum(r.clear.num_misses for r in results)
    cfp = sum(r.clear.num_false_positives for r in results)
    idsw = sum(r.clear.num_switches for r in results)
    motp_sum = sum(r.clear.motp * r.clear.num_matches for r in results)
    idtp = sum(r.identity.idtp for r in results)
    idfn = sum(r.identity.idfn for r in results)
    idfp = sum(r.identity.idfp for r in results)
    mean = lambda v: sum(v) / len(v)  # noqa: E731
    metrics = {
        "HOTA": mean(hota), "DetA": mean(det_a), "AssA": mean(ass_a), "LocA": mean(loc_a),
        "AssRe": mean(ass_re), "AssPr": mean(ass_pr),
        "MOTA": (ctp - cfp - idsw) / max(1.0, ctp + cfn), "MOTP": motp_sum / max(1.0, ctp),
        "CLR_TP": ctp, "CLR_FN": cfn, "CLR_FP": cfp, "IDSW": idsw,
        "MT": sum(r.clear.mt for r in results), "PT": sum(r.clear.pt for r in results),
        "ML": sum(r.clear.ml for r in results), "Frag": sum(r.clear.frag for r in results),
        "IDF1": idtp / max(1.0, idtp + 0.5 * idfp + 0.5 * idfn), "IDTP": idtp, "IDFN": idfn, "IDFP": idfp,
    }
    per_alpha = {"HOTA": hota, "DetA": det_a, "AssA": ass_a, "LocA": loc_a,
                 "HOTA_TP": [int(v) for v in tp], "HOTA_FN": [int(v) for v in fn], "HOTA_FP": [int(v) for v in fp]}
    return metrics, per_alpha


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
    lengths = {}
    for s in seqs:
        ini = configparser.ConfigParser()
        ini.read(os.path.join(gt_root, s, "seqinfo.ini"))
        lengths[s] = int(ini["Sequence"]["seqLength"])

    times, cpu_times, eval_times = [], [], []
    for _ in range(max(1, args.repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        results, eval_s = [], 0.0
        for s in seqs:
            frames = load_sequence(os.path.join(gt_root, s, "gt", "gt.txt"),
                                   os.path.join(tracker_root, s + ".txt"), lengths[s])
            e0 = time.perf_counter()
            gt_ids, gt_boxes, pr_ids, pr_boxes = frames
            results.append(motrics.evaluate(motrics.Frames(gt_ids, gt_boxes), motrics.Frames(pr_ids, pr_boxes),
                                            iou_threshold=0.5, box_format="xyxy"))
            eval_s += time.perf_counter() - e0
        combined = combine(results)
        times.append(time.perf_counter() - t0)
        cpu_times.append(time.process_time() - c0)
        eval_times.append(eval_s)
    if args.json:
        sequences = {}
        for s, r in zip(seqs, results):
            m, pa = sequence_values(r)
            sequences[s] = {"metrics": m, "per_alpha": pa}
        with open(args.json, "w") as f:
            json.dump({"combined": combined[0], "per_alpha": combined[1], "sequences": sequences}, f)
    print(json.dumps({
        "tool": "motrics", "version": motrics.__version__, "processes": 1, "sequences": len(seqs),
        "times_s": times, "cpu_times_s": cpu_times, "evaluate_only_s": eval_times,
        "best_s": min(times), "median_s": statistics.median(times),
    }))


if __name__ == "__main__":
    main()

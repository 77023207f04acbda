#!/usr/bin/env python3
"""Compares two results files in the `xtask metrics` JSON format.

Usage: compare_json.py OURS.json PEER.json [--tolerance 1e-9] [--combined-only]

Checks every number the peer reports (combined metrics, combined per-alpha
arrays and, unless --combined-only, every sequence's): integers exactly, floats
within the tolerance. Names the peer lacks are skipped (motrics reports fewer
fields). Prints a summary line and the first mismatches; exit 1 on any mismatch.
"""

import argparse
import json
import sys


def numbers(prefix, metrics, per_alpha):
    for k, v in (metrics or {}).items():
        yield f"{prefix}metrics.{k}", v
    for k, arr in (per_alpha or {}).items():
        for i, v in enumerate(arr):
            yield f"{prefix}per_alpha.{k}[{i}]", v


def flat(doc, combined_only):
    out = dict(numbers("combined.", doc.get("combined"), doc.get("per_alpha")))
    if not combined_only:
        for seq, r in (doc.get("sequences") or {}).items():
            out.update(numbers(f"{seq}.", r.get("metrics"), r.get("per_alpha")))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ours")
    ap.add_argument("peer")
    ap.add_argument("--tolerance", type=float, default=1e-9)
    ap.add_argument("--combined-only", action="store_true")
    args = ap.parse_args()
    ours = flat(json.load(open(args.ours)), args.combined_only)
    peer = flat(json.load(open(args.peer)), args.combined_only)
    bad, checked, max_diff = [], 0, 0.0
    for name, want in peer.items():
        if name not in ours:
            continue
        got = ours[name]
        checked += 1
        if isinstance(want, int) and not isinstance(want, bool):
            if got != want:
                bad.append(f"{name}: peer {want}, ours {got}")
        else:
            d = abs(float(got) - float(want))
            max_diff = max(max_diff, d)
            if not d <= args.tolerance:
                bad.append(f"{name}: peer {want!r}, ours {got!r} (diff {d:.3e})")
    print(f"{checked} values compared, {len(bad)} mismatches, max float diff {max_diff:.3e}")
    for line in bad[:20]:
        print("  " + line)
    sys.exit(1 if bad or checked == 0 else 0)


if __name__ == "__main__":
    main()

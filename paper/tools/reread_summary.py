#!/usr/bin/env python3
"""Summarise a phase diagram's re-read (`pollen phase-reread`): for every point, the regime
and symmetry measures before and after, from data/phase_n<k>/<point>/point.json.

Usage: python3 paper/tools/reread_summary.py data/phase_n3 [--changed]
"""
import glob
import json
import os
import sys

def main():
    root = sys.argv[1]
    only_changed = "--changed" in sys.argv
    rows, stale, changed = [], [], 0
    for path in sorted(glob.glob(os.path.join(root, "*", "point.json"))):
        p = os.path.basename(os.path.dirname(path))
        r = json.load(open(path))
        prev = r.get("reread")
        if prev is None:
            stale.append(p)
            continue
        ch = prev["regime"] != r["regime"]
        mv_old, mv_new = prev.get("min_volume_regime"), (r.get("min_volume_end") or {}).get("regime")
        ch_mv = mv_old != mv_new
        changed += ch or ch_mv
        if only_changed and not (ch or ch_mv):
            continue
        rows.append((p, r["branch"], prev["regime"], r["regime"], prev["cn"], r["cn"],
                     prev["mirror"], r["mirror"], prev["elongation"], r["elongation"],
                     mv_old, mv_new, prev.get("min_volume_dv"), r.get("min_volume_dv"),
                     prev["seconds"]))
    print("point branch regime(old->new) cn(old->new) mirror(old->new) elongation(old->new) "
          "min_volume_regime(old->new) min_volume_dv(old->new) seconds")
    for x in rows:
        print(f"{x[0]} {x[1]} {x[2]}->{x[3]} {x[4]:.4f}->{x[5]:.4f} {x[6]:.4f}->{x[7]:.4f} "
              f"{x[8]:.4f}->{x[9]:.4f} {x[10]}->{x[11]} {x[12]}->{x[13]} {x[14]:.0f}")
    n = len(glob.glob(os.path.join(root, "*", "point.json")))
    print(f"re-read {n - len(stale)} of {n}; regime changed (at the diagram's volume or the "
          f"minimum-volume end) at {changed}; not re-read: {' '.join(stale) or 'none'}")

if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Aggregate numbers of the n = 1 re-read quoted in paper/report.md: regime transitions at 0.35,
agreement with the one-off re-read (data/phase_n1_rest_frame.csv), changes of the minimum-volume
ends, closed-end mirror range, re-read time.

Usage (from the repository root): python3 paper/tools/reread_n1_compare.py
"""
import csv, glob, json, os, collections
root = "data/phase_n1"
rf = {r["point"]: r for r in csv.DictReader(open("data/phase_n1_rest_frame.csv"))}
pts = {os.path.basename(os.path.dirname(p)): json.load(open(p)) for p in glob.glob(root + "/*/point.json")}
v2 = {k: r for k, r in pts.items() if r.get("reread")}
print("re-read", len(v2), "of", len(pts))
tr = collections.Counter((r["reread"]["regime"], r["regime"]) for r in v2.values())
print("0.35 transitions", dict(tr))
print("0.35 regimes now (mixed)", collections.Counter(r["regime"] for r in pts.values()))
shared = [k for k in v2 if k in rf]
agree = [k for k in shared if rf[k]["rest_frame_regime"] == v2[k]["regime"]]
dm = max(abs(float(rf[k]["rest_frame_mirror"]) - v2[k]["mirror"]) for k in shared) if shared else None
print("shared with rest_frame csv", len(shared), "agree", len(agree), "max mirror diff", dm)
for k in shared:
    if k not in agree: print("  disagree", k, rf[k]["rest_frame_regime"], v2[k]["regime"])
ends = [(k, r["reread"]["min_volume_regime"], r["min_volume_end"]["regime"], r["min_volume_end"]["mirror"] - r["reread"]["min_volume_mirror"], r["reread"]["min_volume_dv"], r["min_volume_end"]["dv"]) for k, r in v2.items()]
print("end regime transitions", collections.Counter((a, b) for _, a, b, _, _, _ in ends))
print("end mirror delta range", min(e[3] for e in ends), max(e[3] for e in ends))
for e in ends:
    if abs(e[4] - e[5]) > 1e-9: print("  end dv changed", e[0], e[4], "->", e[5])
cm = [r["min_volume_end"]["mirror"] for r in pts.values() if r["min_volume_end"]["n_closed"] > 0 or r["min_volume_end"].get("crossed")]
print("closed-end mirror range", min(cm), max(cm), len(cm))
s = [r["reread"]["seconds"] for r in v2.values()]
print("reread seconds min/max/sum", min(s), max(s), sum(s))

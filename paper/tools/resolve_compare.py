#!/usr/bin/env python3
"""Compare the points of a diagram solved again from scratch (`pollen run <scene> --data NEW`)
with the committed search results, point by point: answer branch, energy, regime, analysis
version, wall time. Only the points both directories hold are listed (so two partial
re-solves can be compared too).

Usage (from the repository root):
    python3 paper/tools/resolve_compare.py data/phase_n3 data/resolve_n3/phase_n3
"""
import glob, json, os, sys

old_dir, new_dir = sys.argv[1], sys.argv[2]
rows = []
for p in sorted(glob.glob(os.path.join(new_dir, "*", "point.json"))):
    name = os.path.basename(os.path.dirname(p))
    old_path = os.path.join(old_dir, name, "point.json")
    if not os.path.exists(old_path):
        continue
    new = json.load(open(p))
    old = json.load(open(old_path))
    rel = (new["energy"] - old["energy"]) / abs(old["energy"])
    rows.append((new["f"], new["gamma"], name, old, new, rel))
rows.sort(key=lambda r: (r[0], r[1]))
print("point | branch old -> new | E old -> new (rel) | regime old -> new | converged | v | seconds")
for f, g, name, o, n, rel in rows:
    print(f"{name} | {o['branch']} -> {n['branch']} | {o['energy']:.5f} -> {n['energy']:.5f} ({rel:+.1e})"
          f" | {o['regime']} -> {n['regime']} | {o['converged']} -> {n['converged']}"
          f" | v{o.get('analysis_version', 1)} -> v{n.get('analysis_version', 1)} | {n['seconds']:.0f}")
same = sum(1 for r in rows if abs(r[5]) <= 1e-9)
lower = sum(1 for r in rows if r[5] < -1e-9)
higher = sum(1 for r in rows if r[5] > 1e-9)
regime = sum(1 for r in rows if r[3]["regime"] != r[4]["regime"])
print(f"{len(rows)} points: energy same to 1e-9 at {same}, lower at {lower}, higher at {higher};"
      f" regime changed at {regime}; point time {sum(r[4]['seconds'] for r in rows):.0f} s")
# Where the new point time went: by gamma (the gamma = 300 row dominates) and by branch kind.
total = sum(r[4]["seconds"] for r in rows) or 1.0
by_gamma = {}
for r in rows:
    by_gamma[r[1]] = by_gamma.get(r[1], 0.0) + r[4]["seconds"]
print("point time by gamma: " + ", ".join(
    f"{g:g} {s:.0f} s ({100 * s / total:.1f} %)" for g, s in sorted(by_gamma.items())))
by_branch = {}
for r in rows:
    for b in r[4]["branches"]:
        kind = b["name"].split("-")[0]
        by_branch[kind] = by_branch.get(kind, 0.0) + b["seconds"]
print("branch time: " + ", ".join(
    f"{k} {s:.0f} s ({100 * s / total:.1f} %)" for k, s in sorted(by_branch.items())))

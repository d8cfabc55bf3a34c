#!/usr/bin/env python3
"""Compare the pathways of run directories solved again (say, by `make figures` on a fresh
clone, which re-solves every pathway whose shapes git does not keep) with the committed ones:
per run the largest relative energy difference over the (direction, dv) rows both hold, and
the rows that did not converge now.

Usage (from the root of the checkout that solved them again):
    python3 paper/tools/pathway_compare.py REV data/tricolpate/g7000_f0.01 data/area/a0.25 ...
REV is the commit holding the committed pathways (for the 2026-12-22 fresh clone: f03c95c).
With --rows (before REV) every row both hold is printed: direction, dv, committed and new
energy, relative difference, committed and new `converged`.
"""
import csv, io, subprocess, sys

args = sys.argv[1:]
rows = "--rows" in args
args = [a for a in args if a != "--rows"]
rev, runs = args[0], args[1:]
for run in runs:
    path = f"{run}/pathway.csv"
    text = subprocess.run(["git", "show", f"{rev}:{path}"], check=True,
                          capture_output=True, text=True).stdout
    old = {(r["direction"], r["dv"]): r for r in csv.DictReader(io.StringIO(text))}
    new = list(csv.DictReader(open(path)))
    worst, where = 0.0, None
    for r in new:
        o = old.get((r["direction"], r["dv"]))
        if o is None:
            continue
        a, b = float(o["energy"]), float(r["energy"])
        d = abs(b - a) / abs(a) if a else abs(b - a)
        if rows:
            print(f"  {r['direction']} {r['dv']}: {a:.10g} -> {b:.10g} ({d:.1e}), "
                  f"converged {o['converged']} -> {r['converged']}")
        if d > worst:
            worst, where = d, (r["direction"], r["dv"], a, b, o["converged"], r["converged"])
    unconv = [(r["direction"], r["dv"], r["kkt"]) for r in new if r["converged"] != "true"]
    print(f"{run}: {len(new)} rows (committed {len(old)}), largest relative energy difference "
          f"{worst:.1e} at {where}; not converged now: {unconv}")

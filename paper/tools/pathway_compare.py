#!/usr/bin/env python3
"""Compare the pathways of run directories solved again (say, by `make figures` on a fresh
clone, which re-solves every pathway whose shapes git does not keep) with the committed ones:
per run the largest relative energy difference over the (direction, dv) rows both hold, and
the rows that did not converge now.

Usage (from the root of the checkout that solved them again):
    python3 paper/tools/pathway_compare.py REV data/tricolpate/g7000_f0.01 data/area/a0.25 ...
REV is the commit holding the committed pathways (for the 2026-12-22 fresh clone: f03c95c).
With --rows (before REV) every row both hold is printed: direction, dv, committed and new
energy, relative difference, committed and new `converged`, iterations before and after.

Two run directories instead of a revision (say, one pathway solved before and after a solver
change):
    python3 paper/tools/pathway_compare.py --rows --dir BEFORE_DIR AFTER_DIR
Each summary line also counts the rows that are bit-identical (same energy and same number of
Newton iterations).
"""
import csv, io, subprocess, sys

args = sys.argv[1:]
rows = "--rows" in args
by_dir = "--dir" in args
args = [a for a in args if a not in ("--rows", "--dir")]
if by_dir:
    pairs = [(f"{args[0]}/pathway.csv", open(f"{args[0]}/pathway.csv").read(), args[1])]
else:
    rev = args[0]
    pairs = [(f"{rev}:{run}/pathway.csv",
              subprocess.run(["git", "show", f"{rev}:{run}/pathway.csv"], check=True,
                             capture_output=True, text=True).stdout, run) for run in args[1:]]
for ref, text, run in pairs:
    path = f"{run}/pathway.csv"
    old = {(r["direction"], r["dv"]): r for r in csv.DictReader(io.StringIO(text))}
    new = list(csv.DictReader(open(path)))
    worst, where, same = 0.0, None, 0
    for r in new:
        o = old.get((r["direction"], r["dv"]))
        if o is None:
            continue
        a, b = float(o["energy"]), float(r["energy"])
        d = abs(b - a) / abs(a) if a else abs(b - a)
        if a == b and o["iterations"] == r["iterations"]:
            same += 1
        if rows:
            print(f"  {r['direction']} {r['dv']}: {a:.10g} -> {b:.10g} ({d:.1e}), "
                  f"converged {o['converged']} -> {r['converged']}, "
                  f"iterations {o['iterations']} -> {r['iterations']}")
        if d > worst:
            worst, where = d, (r["direction"], r["dv"], a, b, o["converged"], r["converged"])
    unconv = [(r["direction"], r["dv"], r["kkt"]) for r in new if r["converged"] != "true"]
    print(f"{run}: {len(new)} rows ({ref}: {len(old)}), {same} bit-identical, largest relative "
          f"energy difference {worst:.1e} at {where}; not converged now: {unconv}")

#!/usr/bin/env python3
"""Compare two run directories of the same pathway row by row (say, one solved before and one
after a solver change): how many (direction, dv) rows are bit-identical (same energy and same
Newton iteration count), and for every other row the iterations before and after, `converged`
after, and the relative energy difference (after - before) / before.

Usage:
    python3 paper/tools/pathway_diff.py BEFORE_DIR AFTER_DIR
Each directory holds the `pathway.csv` that `pollen fold` / `pollen run` writes.
"""
import csv
import sys

before_dir, after_dir = sys.argv[1:3]
before = {(r["direction"], r["dv"]): r for r in csv.DictReader(open(f"{before_dir}/pathway.csv"))}
after = list(csv.DictReader(open(f"{after_dir}/pathway.csv")))
same, differ = 0, []
for r in after:
    o = before.get((r["direction"], r["dv"]))
    if o is None:
        continue
    a, b = float(o["energy"]), float(r["energy"])
    if a == b and o["iterations"] == r["iterations"]:
        same += 1
    else:
        rel = (b - a) / abs(a) if a != 0 else float("inf")
        differ.append((r["direction"], r["dv"], o["iterations"], r["iterations"], r["converged"], rel))
print(f"{after_dir}: {same} of {len(after)} rows bit-identical to {before_dir}")
for d, dv, i0, i1, conv, rel in differ:
    print(f"  {d} {dv}: iterations {i0} -> {i1}, converged {conv}, energy {rel:+.1e}")

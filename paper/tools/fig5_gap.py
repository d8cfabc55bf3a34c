#!/usr/bin/env python3
"""Per volume, the equatorial size and polar half-length of two pathways and their difference
(the Fig. 5 reproduction row: where gamma = 1000 and gamma = 10000 part).

Usage: python3 paper/tools/fig5_gap.py data/tricolpate/g1000_f0.01 data/tricolpate/g10000_f0.01
"""
import csv, sys

a, b = ({r["dv"]: r for r in csv.DictReader(open(f"{d}/pathway.csv")) if r["direction"] == "forward"}
        for d in sys.argv[1:3])
print("dv | eq_size A - B | eq_size A, B | z_size A, B")
for dv in a:
    if dv in b:
        ea, eb = float(a[dv]["eq_size"]), float(b[dv]["eq_size"])
        print(f"{dv} | {ea - eb:+.4f} | {ea:.4f}, {eb:.4f} | "
              f"{float(a[dv]['z_size']):.4f}, {float(b[dv]['z_size']):.4f}")

#!/usr/bin/env python3
"""Compare a phase diagram's collected CSV before and after its neighbour refinement was redone
(`refine.json` removed, `pollen phase-refine <scene>` run again): per point the answer branch,
energy, regime and analysis version, then the counts quoted in paper/report.md.

Usage (from the repository root):
    python3 paper/tools/rerefine_compare.py data/phase_n2 REV
REV is the commit holding the CSV before the redo (for n = 2: f03c95c). The refinement's own
numbers (solves, rounds, seconds, recovered shapes) are in `<data>/<scene>/refine.json`.
"""
import collections, csv, io, json, subprocess, sys

stem, rev = sys.argv[1], sys.argv[2]
old_text = subprocess.run(["git", "show", f"{rev}:{stem}.csv"], check=True,
                          capture_output=True, text=True).stdout
old = {(r["f"], r["gamma"]): r for r in csv.DictReader(io.StringIO(old_text))}
new = {(r["f"], r["gamma"]): r for r in csv.DictReader(open(stem + ".csv"))}
assert old.keys() == new.keys(), "the two CSVs hold different grids"

key = lambda k: (float(k[0]), float(k[1]))
print("f gamma | branch old -> new | E old -> new (rel) | regime old -> new | version old -> new")
rel = {}
for k in sorted(new, key=key):
    o, n = old[k], new[k]
    eo, en = float(o["energy"]), float(n["energy"])
    rel[k] = (en - eo) / abs(eo)
    flag = "" if (o["regime"] == n["regime"] and abs(rel[k]) < 1e-6) else "  *"
    print(f"{k[0]} {k[1]} | {o['branch']} -> {n['branch']} | {eo:.5f} -> {en:.5f} ({rel[k]:+.1e})"
          f" | {o['regime']} -> {n['regime']} | v{o['analysis_version']} -> v{n['analysis_version']}{flag}")

print()
print("regime transitions", dict(collections.Counter((old[k]["regime"], new[k]["regime"]) for k in new)))
print("regimes now", dict(collections.Counter(r["regime"] for r in new.values())))
print("n_closed now", dict(collections.Counter(r["n_closed"] for r in new.values())))
print("analysis versions now", dict(collections.Counter(r["analysis_version"] for r in new.values())))
print("converged now", dict(collections.Counter(r["converged"] for r in new.values())))
lower = sorted((v, k) for k, v in rel.items() if v < -1e-6)
higher = sorted(((v, k) for k, v in rel.items() if v > 1e-6), reverse=True)
same = sum(1 for v in rel.values() if abs(v) <= 1e-6)
print(f"energy: {same} within 1e-6 relative, {len(lower)} lower, {len(higher)} higher")
for v, k in lower[:5]:
    print(f"  lowest: f {k[0]} gamma {k[1]} {float(old[k]['energy']):.4f} -> {float(new[k]['energy']):.4f} ({v:+.2e})")
for v, k in higher[:5]:
    print(f"  highest: f {k[0]} gamma {k[1]} {float(old[k]['energy']):.4f} -> {float(new[k]['energy']):.4f} ({v:+.2e})")
d_el = max(abs(float(new[k]["elongation"]) - float(old[k]["elongation"])) / float(old[k]["elongation"]) for k in new)
print(f"largest relative elongation change {d_el:.3%}")
src = collections.Counter(r["branch"].split("-")[0] for r in new.values())
print("answer branches now", dict(src))

st = json.load(open(f"{stem}/refine.json"))
rep = st["report"]
print("refine.json: rounds", rep.get("rounds"), "solves", rep.get("solves"),
      "seconds %.0f" % rep.get("seconds", 0), "recover_seconds %.0f" % rep.get("recover_seconds", 0),
      "recovered", len(rep.get("recovered", [])), "without_answer", rep.get("without_answer"),
      "improved", len(rep.get("improved", [])), "refined points", len(st["refined"]))

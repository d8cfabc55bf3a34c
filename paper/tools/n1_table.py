#!/usr/bin/env python3
"""Print the report's n = 1 table and its summary numbers from data/phase_n1/*/point.json.

Usage: python3 paper/tools/n1_table.py [data/phase_n1]

Reads the search result of every point (the answer at Delta V/V0 = 0.35 and the end of the
closure-ruled continuation, `min_volume_end`), so the table in paper/report.md ("n = 1 at the
paper's resolution") can be regenerated and checked against the committed data. The last column
is the version of the shape analysis that read the point (`analysis_version`, 1 when absent:
1 = raw positions, 2 = rest frame; `pollen phase-reread` brings a point to the current one).
"""
import glob
import json
import os
import sys

root = sys.argv[1] if len(sys.argv) > 1 else "data/phase_n1"
points = []
for path in glob.glob(os.path.join(root, "*", "point.json")):
    with open(path) as fh:
        points.append(json.load(fh))
points.sort(key=lambda r: (r["f"], r["gamma"]))

def ended_by(end):
    """The rule that ended the continuation (phase::MIN_VOLUME_RULE), from its stop and reason."""
    stop, why = end["stop"], end.get("condition") or ""
    if stop == "max_dv":
        return "cap 0.9"
    if stop == "condition" and "closed" in why:
        return "closed"
    if stop == "condition" and "opening again" in why:
        return "reopening"
    if stop == "condition" and "intersect" in why:
        return "self-intersection"
    return f"{stop} ({why})" if why else stop


def version(r):
    """The analysis version that read the point; files written before it was recorded are 1."""
    return r.get("analysis_version", 1)


def widest(values):
    vals = [v for v in values if v is not None]
    return max(vals) if vals else None


print("| f | gamma | regime at 0.35 | E/rho_ex at 0.35 | end Delta V/V0 | ended by | regime at the end "
      "| rim opening at the end (a) | mirror at the end (R0) | edge strain min / max at the end "
      "| point wall time (s) | analysis |")
print("| --- " * 12 + "|")
for r in points:
    e = r["min_volume_end"]
    g = r["gamma"]
    print(f"| {r['f']:g} | {g:g} | {r['regime']} | {r['energy']:.3f} | {e['dv']:.2f} | {ended_by(e)} "
          f"| {e['regime']} | {widest(e['opening_a']):.1f} | {e['mirror']:.3f} "
          f"| {100 * e['strain_min']:.0f} % / +{100 * e['strain_max']:.0f} % | {r['seconds']:.0f} | v{version(r)} |")

print()
n = len(points)
print(f"points: {n}")
for v in sorted({version(r) for r in points}):
    print(f"read by analysis version {v}: {sum(version(r) == v for r in points)}")
print("converged at 0.35:", sum(r["converged"] for r in points), "n_closed at 0.35 > 0:",
      sum(r["n_closed"] > 0 for r in points), "intersections:", sum(r["intersections"] for r in points))
for reg in ("open", "asymmetric", "symmetric", "closed"):
    sel = [r for r in points if r["regime"] == reg]
    if sel:
        m = [r["mirror"] for r in sel]
        print(f"at 0.35 {reg}: {len(sel)}, mirror {min(m):.3f} - {max(m):.3f}")
closed = [r for r in points if ended_by(r["min_volume_end"]) == "closed"]
print("closed:", len(closed))
for f in sorted({r["f"] for r in points}):
    row = [r for r in points if r["f"] == f]
    c = [r for r in row if ended_by(r["min_volume_end"]) == "closed"]
    dvs = [r["min_volume_end"]["dv"] for r in c]
    span = f" at {min(dvs):.2f} - {max(dvs):.2f}" if dvs else ""
    print(f"  f = {f:g}: closed at gamma {[int(r['gamma']) for r in c]}{span}; "
          f"not: {[int(r['gamma']) for r in row if r not in c]}")
for stop in sorted({ended_by(r["min_volume_end"]) for r in points}):
    sel = [f"f{r['f']:g}_g{r['gamma']:g}" for r in points if ended_by(r["min_volume_end"]) == stop]
    print(f"ended by {stop}: {len(sel)}" + (f" {sel}" if len(sel) < 5 else ""))
if closed:
    m = [r["min_volume_end"]["mirror"] for r in closed]
    ex = [r["min_volume_end"]["exine_strain_min"] for r in closed]
    ey = [r["min_volume_end"]["exine_strain_max"] for r in closed]
    print(f"closed ends: mirror {min(m):.3f} - {max(m):.3f}, regimes "
          f"{sorted({r['min_volume_end']['regime'] for r in closed})}, exine strain "
          f"{100 * min(ex):.1f} % / +{100 * max(ey):.1f} %")
s = [r["seconds"] for r in points]
print(f"wall time per point: {min(s):.0f} - {max(s):.0f} s, mean {sum(s) / n:.0f} s, sum {sum(s):.0f} s")

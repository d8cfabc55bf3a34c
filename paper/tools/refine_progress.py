#!/usr/bin/env python3
"""How far a neighbour refinement in progress has got, from its checkpoints alone: for every
point of a phase diagram's data directory, the search answer (`<point>/point.json`) beside the
lowest admissible neighbour solve checkpointed so far (`<point>/refine-partial/neighbour-*.json`:
converged, finite energy, no self-intersection, the rule of `phase::admissible`).

These are interim numbers: the refinement adopts a lower solve only at the end of its round,
may find lower ones in later rounds, and writes `refined.json` and `refine.json` when it ends;
the finished diagram's CSV is the record. A point without checkpoints (none written yet, or the
refinement finished and removed them) shows only its search answer.

Usage (from the repository root):
    python3 paper/tools/refine_progress.py data/resolve_n3/phase_n3
"""
import collections, glob, json, math, os, sys

root = sys.argv[1]
rows = []
for path in sorted(glob.glob(os.path.join(root, "*", "point.json"))):
    point = os.path.basename(os.path.dirname(path))
    r = json.load(open(path))
    best, solves = None, 0
    for c in glob.glob(os.path.join(os.path.dirname(path), "refine-partial", "neighbour-*.json")):
        b = json.load(open(c)).get("branch")
        solves += 1
        if not b or not b["converged"] or not math.isfinite(b["energy"]) or b["intersections"]:
            continue
        if best is None or b["energy"] < best["energy"]:
            best = b
    rows.append((float(r["f"]), float(r["gamma"]), point, r, best, solves))

lower = []
print("point | search answer (regime, elongation, closed) | lowest admissible neighbour solve so far | rel")
for f, g, point, r, b, n in sorted(rows):
    line = f"{point} | {r['energy']:.4f} ({r['regime']}, {r['elongation']:.2f}, {r['n_closed']})"
    if b is None:
        print(line + f" | none of {n} solves")
        continue
    rel = (b["energy"] - r["energy"]) / abs(r["energy"])
    flag = ""
    if rel < -1e-6:
        lower.append((rel, point, r, b))
        flag = "  *"
    print(line + f" | {b['energy']:.4f} ({b['regime']}, {b['elongation']:.2f}, {b['n_closed']}) "
          f"from {b['name'].removeprefix('neighbour-')} | {rel:+.1e}{flag}")
total = sum(n for *_, n in rows)
print(f"\n{len(rows)} points, {total} neighbour solves checkpointed; lower than the search answer "
      f"(by more than 1e-6 relative) at {len(lower)}")
if lower:
    lo = min(lower)
    print(f"largest drop: {lo[1]} {lo[2]['energy']:.4f} -> {lo[3]['energy']:.4f} ({lo[0]:+.1%})")
    print("regime changes among them",
          dict(collections.Counter((r["regime"], b["regime"]) for _, _, r, b in lower
                                   if r["regime"] != b["regime"])))

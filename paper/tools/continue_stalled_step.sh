#!/bin/bash
# Continue a step that stopped unconverged, in solves of at most 200 Newton iterations each
# (the cap before 9cf6722), each from the previous solve's shape, until one converges.
# This is how the report's "Cost" section measured the gamma = 1000, f = 0.01 step at 0.35
# (a fresh clone's stalled forward_0.35.ply; 200 + 200 + 26 iterations to kkt 5e-9 at 4.6833).
#
# Usage: paper/tools/continue_stalled_step.sh SHAPE.ply GAMMA F DV OUTDIR [MAX_SOLVES]
# Prints one line per solve: energy, kkt, converged, iterations, regime, n_closed,
# barrier_faces, contact_pairs, elongation.
set -euo pipefail
shape=$1 gamma=$2 f=$3 dv=$4 out=$5 max=${6:-10}
bin=${POLLEN:-./target/release/pollen}
for k in $(seq 1 "$max"); do
  run="$out/solve_$k"
  "$bin" --quiet fold --gamma "$gamma" --f "$f" --dv "$dv" --seed-shape "$shape" --save "$dv" \
    --out "$run" > "$run.log" 2>&1 || true
  python3 - "$run/pathway.csv" "$k" <<'PY'
import csv, sys
r = next(csv.DictReader(open(sys.argv[1])))
print(sys.argv[2], *(r[c] for c in ["energy", "kkt", "converged", "iterations", "regime",
      "n_closed", "barrier_faces", "contact_pairs", "elongation"]), flush=True)
PY
  conv=$(python3 -c "import csv,sys; print(next(csv.DictReader(open(sys.argv[1])))['converged'])" "$run/pathway.csv")
  [ "$conv" = "true" ] && break
  shape="$run/shapes/forward_$dv.ply"
done

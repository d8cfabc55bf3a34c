#!/usr/bin/env bash
# Put a neighbour refinement computed on a copy of a committed diagram in place of that
# diagram's refinement, and rebuild its CSVs and figures.
#
# A refinement of a paper-resolution diagram takes hours, so it is run on a copy
# (data/refine_n<k>/phase_n<k>, with the committed point.json files) while the committed diagram
# stays as it is:
#   pollen phase-refine pipeline/phase_n<k>.toml --rounds 20 --data data/refine_n<k>
# This script refuses, and changes nothing, unless that refinement is finished (its refine.json
# is written last) and was computed from exactly the committed search results (every point.json
# of the copy byte for byte the committed one), and the tracked files are unchanged.
# It then sets the scene's `[refine] rounds` to the refinement's round cap (the refinement's
# stamp holds it, so `pollen run` keeps it), replaces every refined.json and refine.json of
# data/phase_n<k> with the copy's, moves the answer shapes over (untracked; the next refinement
# need not recompute them), and rebuilds the diagram's CSVs. It does not draw: a figure drawn
# before the adoption is committed would name a dirty tree in its provenance.
#
# Usage: paper/tools/adopt_refine.sh <k>   (k = 1, 2, 3 or 4; from anywhere in the repository)
# Afterwards: review `git diff`, the scene's comment on [refine]; commit the scene and
# data/phase_n<k>*; then `make figures` (redraws the figures of the changed CSV) and commit them;
# update the report and README.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"

die() {
    echo "error: $*" >&2
    exit 1
}

[ $# -eq 1 ] && [[ $1 =~ ^[1-4]$ ]] || die "usage: $0 <k>, k = 1, 2, 3 or 4"
k=$1
name=phase_n$k
scene=pipeline/$name.toml
src=data/refine_n$k/$name
dst=data/$name

[ -f "$src/refine.json" ] || die "$src/refine.json is missing: the refinement has not finished"
rounds=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["rounds"])' "$src/refine.json")
[[ $rounds =~ ^[0-9]+$ ]] || die "$src/refine.json: no round cap"
points=0
for d in "$dst"/*/; do
    p=$(basename "$d")
    [ -f "$d/point.json" ] || continue
    cmp -s "$d/point.json" "$src/$p/point.json" ||
        die "$src/$p/point.json is not the committed search result: refined from other inputs"
    points=$((points + 1))
done
[ "$points" -gt 0 ] || die "$dst holds no points"
grep -q '^\[refine\]' "$scene" || die "$scene has no [refine] table"
git diff --quiet HEAD -- || die "tracked files are changed: commit or stash them first"

cargo build --release --quiet
bin=target/release/pollen

# The round cap in the scene's [refine] table (the first `rounds =` line after it).
python3 - "$scene" "$rounds" <<'EOF'
import re, sys
path, rounds = sys.argv[1], sys.argv[2]
text = open(path).read()
head, sep, tail = text.partition("[refine]")
tail, n = re.subn(r"(?m)^rounds\s*=\s*\d+", f"rounds = {rounds}", tail, count=1)
if n != 1:
    sys.exit(f"error: {path}: no `rounds =` line in [refine]")
open(path, "w").write(head + sep + tail)
EOF

for d in "$dst"/*/; do
    p=$(basename "$d")
    rm -f "$d/refined.json"
    [ -f "$src/$p/refined.json" ] && cp "$src/$p/refined.json" "$d/refined.json"
    [ -f "$src/$p/answer.ply" ] && mv "$src/$p/answer.ply" "$d/answer.ply"
done
cp "$src/refine.json" "$dst/refine.json"

"$bin" phase-collect "$scene"
echo "adopted: $dst refined ($rounds rounds) from $src; scene $scene rounds = $rounds"
echo "next: commit $scene and $dst* (refined.json, refine.json, the CSVs), then draw the figures"
echo "from the clean tree, so their provenance names that commit: make figures"

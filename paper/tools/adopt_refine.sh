#!/usr/bin/env bash
# Put a neighbour refinement computed on a copy of a committed diagram in place of that
# diagram's refinement, and rebuild its CSVs and figures.
#
# A refinement of a paper-resolution diagram takes hours, so it is run on a copy
# (data/refine_n<k>/phase_n<k>, with the committed point.json files) while the committed diagram
# stays as it is:
#   pollen phase-refine pipeline/phase_n<k>.toml --rounds 20 --data data/refine_n<k>
# The copy may also have been re-read first (`pollen phase-reread ... --data data/refine_n<k>`,
# which rewrites a point's reading but not its search result).
# This script refuses, and changes nothing, unless that refinement is finished (its refine.json
# is written last) and was computed from the committed search results (every point of the copy
# has the committed point's stamp, answer branch and answer energy to the bit: what the
# refinement's own stamp is made of), and the tracked files are unchanged.
# It then sets the scene's `[refine] rounds` to the refinement's round cap (the refinement's
# stamp holds it, so `pollen run` keeps it), replaces every point.json (the re-read ones
# differ), refined.json and refine.json of data/phase_n<k> with the copy's, moves the answer
# shapes over (untracked; the next refinement need not recompute them), and rebuilds the
# diagram's CSVs. It does not draw: a figure drawn
# before the adoption is committed would name a dirty tree in its provenance.
#
# Usage: paper/tools/adopt_refine.sh <k> [<copy>]   (k = 1, 2, 3 or 4; <copy> the data directory
# of the copy, default data/refine_n<k>; from anywhere in the repository)
# Afterwards: review `git diff`, the scene's comment on [refine]; commit the scene and
# data/phase_n<k>*; then `make figures` (redraws the figures of the changed CSV) and commit them;
# update the report and README.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"

die() {
    echo "error: $*" >&2
    exit 1
}

[ $# -ge 1 ] && [ $# -le 2 ] && [[ $1 =~ ^[1-4]$ ]] ||
    die "usage: $0 <k> [<copy data directory>], k = 1, 2, 3 or 4"
k=$1
name=phase_n$k
scene=pipeline/$name.toml
src=${2:-data/refine_n$k}/$name
dst=data/$name

[ -f "$src/refine.json" ] || die "$src/refine.json is missing: the refinement has not finished"
! cmp -s "$src/refine.json" "$dst/refine.json" ||
    die "$src/refine.json is the committed one: nothing refined in the copy (remove it there and refine)"
rounds=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["rounds"])' "$src/refine.json")
[[ $rounds =~ ^[0-9]+$ ]] || die "$src/refine.json: no round cap"
points=$(python3 - "$dst" "$src" <<'EOF'
import glob, json, os, struct, sys
dst, src = sys.argv[1], sys.argv[2]
n = 0
for p in sorted(glob.glob(os.path.join(dst, "*", "point.json"))):
    name = os.path.basename(os.path.dirname(p))
    q = os.path.join(src, name, "point.json")
    if not os.path.exists(q):
        sys.exit(f"error: {q} is missing: refined from other inputs")
    a, b = json.load(open(p)), json.load(open(q))
    key = lambda r: (r["stamp"], r["branch"], struct.pack("<d", r["energy"]))
    if key(a) != key(b):
        sys.exit(f"error: {q} is not the committed search result (stamp, branch or energy)")
    n += 1
print(n)
EOF
)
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
    cp "$src/$p/point.json" "$d/point.json"
    rm -f "$d/refined.json"
    [ -f "$src/$p/refined.json" ] && cp "$src/$p/refined.json" "$d/refined.json"
    [ -f "$src/$p/answer.ply" ] && mv "$src/$p/answer.ply" "$d/answer.ply"
done
cp "$src/refine.json" "$dst/refine.json"

"$bin" phase-collect "$scene"
echo "adopted: $dst refined ($rounds rounds) from $src; scene $scene rounds = $rounds"
echo "next: commit $scene and $dst* (point.json, refined.json, refine.json, the CSVs), then draw the figures"
echo "from the clean tree, so their provenance names that commit: make figures"

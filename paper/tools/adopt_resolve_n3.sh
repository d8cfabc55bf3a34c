#!/usr/bin/env bash
# Put the finished n = 3 re-solve (data/resolve_n3/phase_n3, data/resolve_n3/RESULT.md) in place
# of the committed n = 3 diagram.
#
# Refuses, and changes nothing, unless the re-solve is complete: all 56 points solved and the
# refinement run (`pollen run pipeline/phase_n3.toml --data data/resolve_n3` writes
# phase_n3/.done only after both), and the tracked files are unchanged (so the adoption is one
# reviewable diff). The point stamps hold the scene, mesh and
# version, not the data directory, so the moved points are up to date for `make figures`.
#
# Usage: paper/tools/adopt_resolve_n3.sh   (from anywhere inside the repository)
# Afterwards: review `git status`, commit data/phase_n3*, then `make figures` (Figs. 3 and 4
# from the clean tree) and commit them; update the report's n = 3 section, the reproduction
# table, README and RESULT.md.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"

src=data/resolve_n3
die() {
    echo "error: $*" >&2
    exit 1
}

[ -f "$src/phase_n3/.done" ] ||
    die "$src/phase_n3/.done is missing: the re-solve or its refinement has not finished"
points=$(find "$src/phase_n3" -mindepth 2 -maxdepth 2 -name point.json | wc -l)
[ "$points" -eq 56 ] || die "$src/phase_n3 holds $points of 56 finished points"
[ -f "$src/phase_n3/refine.json" ] || die "$src/phase_n3/refine.json is missing: not refined"
for f in phase_n3.csv phase_n3.json phase_n3_sections.csv; do
    [ -f "$src/$f" ] || die "$src/$f is missing"
done
git diff --quiet HEAD -- || die "tracked files are changed: commit or stash them first"

cargo build --release --quiet
bin=target/release/pollen

rm -rf data/phase_n3
mv "$src/phase_n3" data/phase_n3
for f in phase_n3.csv phase_n3.json phase_n3_sections.csv; do
    mv "$src/$f" "data/$f"
done
rm -f "$src"/phase_n3_partial.csv "$src"/phase_n3_partial.json "$src"/phase_n3_partial_sections.csv

# The CSV and its sidecar written again from the points in their new place. No figure is drawn
# here: drawn before the adoption is committed, it would name a dirty tree in its provenance.
"$bin" phase-collect pipeline/phase_n3.toml
echo "adopted: data/phase_n3 is the re-solve"
echo "next: commit data/phase_n3*, then draw from the clean tree (make figures: Figs. 3 and 4)"

#!/usr/bin/env bash
# Put the finished n = 3 re-solve (data/resolve_n3/phase_n3, data/resolve_n3/RESULT.md) in place
# of the committed n = 3 diagram and redraw Figs. 3 and 4 from it.
#
# Refuses, and changes nothing, unless the re-solve is complete: all 56 points solved and the
# refinement run (`pollen run pipeline/phase_n3.toml --data data/resolve_n3` writes
# phase_n3/.done only after both), and the tracked files are unchanged (figures are drawn from
# a clean tree, so their provenance names a commit). The point stamps hold the scene, mesh and
# version, not the data directory, so the moved points are up to date for `make figures`.
#
# Usage: paper/tools/adopt_resolve_n3.sh   (from anywhere inside the repository)
# Afterwards: review `git status`, commit data/phase_n3* and figures/fig3.* figures/fig4.*, and
# update the report's n = 3 section, the reproduction table, README and RESULT.md.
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

# The CSV and its sidecar written again from the points in their new place.
"$bin" phase-collect pipeline/phase_n3.toml
"$bin" figure-phase --data data/phase_n3 --name fig3 \
    --title "n = 3 at Delta V/V0 = 0.35: cross-sections, elongation, regime" --out figures/fig3
"$bin" figure-fig4 --data data/phase_n1 --data data/phase_n2 --data data/phase_n3 \
    --data data/phase_n4 --out figures/fig4
echo "adopted: data/phase_n3 is the re-solve; figures/fig3 and figures/fig4 redrawn"

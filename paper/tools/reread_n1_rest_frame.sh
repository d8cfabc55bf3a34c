#!/bin/bash
# Re-read n = 1 answers in the rest frame (report, "Shape descriptors in the rest frame";
# data/phase_n1_rest_frame.csv). First recover the answer shapes into a copy of the data:
#   mkdir -p /tmp/n1data && cp -r data/phase_n1 /tmp/n1data/
#   sed 's/^rounds = 0/rounds = 20/' pipeline/phase_n1.toml > /tmp/phase_n1_refine.toml
#   pollen phase-refine /tmp/phase_n1_refine.toml --data /tmp/n1data   (stop it when enough
#   answer.ply files exist; the recovery comes first, 40 - 250 s a point)
# Then this script solves each recovered answer once more at 0.35 with the current binary
# (/tmp/pollen-final; 0 Newton iterations when the shape is the recorded state) and prints the
# committed regime and mirror measure beside the re-read ones.
for d in /tmp/n1data/phase_n1/f*_g*; do
  p=$(basename $d); [ -f $d/answer.ply ] || continue
  [ -f /tmp/reread/$p/pathway.csv ] && continue
  f=${p#f}; f=${f%_g*}; g=${p#*_g}
  /tmp/pollen-final fold --quiet --n 1 --area 1/3 --psi inf --gamma $g --f $f --r2 592.4 --dv 0.35 \
    --seed-shape $d/answer.ply --out /tmp/reread/$p > /tmp/reread_$p.log 2>&1 || echo "$p failed"
done
python3 - <<'PY'
import csv, json, glob, os
rows=[]
for d in sorted(glob.glob('/tmp/reread/f*')):
    p=os.path.basename(d)
    r=list(csv.DictReader(open(f'{d}/pathway.csv')))[-1]
    c=json.load(open(f'/work/main/data/phase_n1/{p}/point.json'))
    rows.append((p, c['regime'], round(c['mirror'],4), r['regime'], round(float(r['mirror']),4), r['iterations'], float(r['energy'])-c['energy'], c['branch']))
for x in rows: print(*x)
print('re-read', len(rows), 'changed regime', sum(1 for x in rows if x[1]!=x[3]))
PY

#!/bin/sh
# Reproduces detection/data/default_rules.json (the shipped default rule base) and its
# comparison with the hand-made rules on fresh seeds. TAW+S, GA seed 0, inference threshold
# min_psi 1e-3 (DESIGN §5), on example sets made the way the pipeline (qftrack track) sees
# segments: KISS-ICP poses, every candidate segment (--min-points 1).
#   training: simulated office seeds 11-15 (every 2nd frame), hall seeds 12-15 (every 6th frame)
#   test (fresh seeds): office 21, 22; hall 22, 23 (every 4th frame); the sample run's scene
#   (hall seed 2026, 20 s); plus the learning engineer's sets (truth/wheel poses, min 3 points)
# Takes ~15 CPU-minutes. Run from the project root; OUT defaults to /tmp/qftrack_default_rules.
set -e
OUT=${1:-/tmp/qftrack_default_rules}
mkdir -p "$OUT"
K="--odometry kiss --min-points 1"
for s in 11 12 13 14 15; do qftrack examples sim:office:$s --stride 2 $K --out "$OUT/k_o$s.npz"; done
for s in 12 13 14 15; do qftrack examples sim:hall:$s --stride 6 $K --out "$OUT/k_h$s.npz"; done
qftrack learn "$OUT"/k_o11.npz "$OUT"/k_o12.npz "$OUT"/k_o13.npz "$OUT"/k_o14.npz "$OUT"/k_o15.npz \
    "$OUT"/k_h12.npz "$OUT"/k_h13.npz "$OUT"/k_h14.npz "$OUT"/k_h15.npz \
    --method TAW+S --seed 0 --min-psi 1e-3 --out "$OUT/default_rules.json"
# fresh test sets
for s in 21 22; do qftrack examples sim:office:$s $K --out "$OUT/k_o$s.npz"; done
for s in 22 23; do qftrack examples sim:hall:$s --stride 4 $K --out "$OUT/k_h$s.npz"; done
qftrack examples sim:hall:2026:20 $K --out "$OUT/k_sample.npz"
for s in 21 22; do qftrack examples sim:office:$s --out "$OUT/o$s.npz"; done
for s in 22 23; do qftrack examples sim:hall:$s --stride 4 --odometry wheel --out "$OUT/h$s.npz"; done
python learning/data/compare_rules.py \
    "$OUT/k_o21.npz,$OUT/k_o22.npz,$OUT/k_h22.npz,$OUT/k_h23.npz,$OUT/k_sample.npz,$OUT/o21.npz,$OUT/o22.npz,$OUT/h22.npz,$OUT/h23.npz" \
    detection/data/handmade_rules.json "$OUT/default_rules.json"

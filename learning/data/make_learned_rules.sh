#!/bin/sh
# Reproduces learning/data/learned_rules_sim.json (the learned candidate default rule base):
# TAW+S, GA seed 0, on simulated office seeds 11-13 (every 2nd frame, ground-truth poses) and
# hall seeds 12-13 (every 6th frame, drifting wheel odometry). Takes a few CPU-minutes.
set -e
OUT=${1:-/tmp/qftrack_learned_rules}
mkdir -p "$OUT"
for s in 11 12 13; do qftrack examples sim:office:$s --stride 2 --out "$OUT/o$s.npz"; done
for s in 12 13; do qftrack examples sim:hall:$s --stride 6 --odometry wheel --out "$OUT/h$s.npz"; done
qftrack learn "$OUT"/o11.npz "$OUT"/o12.npz "$OUT"/o13.npz "$OUT"/h12.npz "$OUT"/h13.npz \
    --method TAW+S --seed 0 --out "$OUT/learned_rules_sim.json"

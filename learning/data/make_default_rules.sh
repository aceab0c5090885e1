#!/bin/sh
# Reproduces detection/data/default_rules.json (the shipped default rule base) and its
# comparison with the hand-made rules on fresh seeds. Run from the project root with the dev
# venv's qftrack on PATH; OUT defaults to /tmp/qftrack_default_rules. ~25 CPU-minutes.
#   examples: made the way the pipeline (qftrack track) sees segments: KISS-ICP poses, every
#             candidate segment (--min-points 1), summary window w0 = 1 (the detector's
#             default window; seeds the GA's rules at window 1)
#   training: simulated office seeds 11-15 (every 2nd frame), hall seeds 12-15 (every 6th)
#   learning: TAW+S, GA seed 0, population 400, 100 iterations, inference threshold 1e-3 in
#             the GA's fitness_pop and the +S subset selection; the shipped file then infers
#             with min_psi 0 (the paper's inference: better %correct on every fresh kiss set)
#   test:     fresh seeds office 21-23, hall 22-24 (every 4th frame), the sample run's scene
#             (hall seed 2026, 20 s); and the learning engineer's sets (office 21/22 truth poses,
#             hall 22/23 wheel odometry, >= 3 points)
set -e
OUT=${1:-/tmp/qftrack_default_rules}
mkdir -p "$OUT"
K="--odometry kiss --min-points 1"
# the shipped base predates session 5's defaults: rows with some lags missing
# (--no-full-lags), w0 1, the paper's triangle F_s seeds (default_rules_learning.toml)
for s in 11 12 13 14 15; do qftrack examples sim:office:$s --stride 2 $K --w0 1 --no-full-lags --out "$OUT/k1_o$s.npz"; done
for s in 12 13 14 15; do qftrack examples sim:hall:$s --stride 6 $K --w0 1 --no-full-lags --out "$OUT/k1_h$s.npz"; done
qftrack learn "$OUT"/k1_o11.npz "$OUT"/k1_o12.npz "$OUT"/k1_o13.npz "$OUT"/k1_o14.npz \
    "$OUT"/k1_o15.npz "$OUT"/k1_h12.npz "$OUT"/k1_h13.npz "$OUT"/k1_h14.npz "$OUT"/k1_h15.npz \
    --method TAW+S --seed 0 --min-psi 1e-3 --population 400 \
    --config learning/data/default_rules_learning.toml --out "$OUT/learned_1e-3.json"
python -c "import sys; from detection.rules import load_rules, save_rules; b = load_rules(sys.argv[1]); b.min_psi = 0.0; save_rules(sys.argv[2], b)" "$OUT/learned_1e-3.json" "$OUT/default_rules.json"
# fresh test sets (the summary window does not matter for testing; --no-full-lags as before)
for s in 21 22 23; do qftrack examples sim:office:$s $K --no-full-lags --out "$OUT/k_o$s.npz"; done
for s in 22 23 24; do qftrack examples sim:hall:$s --stride 4 $K --no-full-lags --out "$OUT/k_h$s.npz"; done
qftrack examples sim:hall:2026:20 $K --no-full-lags --out "$OUT/k_sample.npz"
for s in 21 22; do qftrack examples sim:office:$s --no-full-lags --out "$OUT/o$s.npz"; done
for s in 22 23; do qftrack examples sim:hall:$s --stride 4 --odometry wheel --no-full-lags --out "$OUT/h$s.npz"; done
T="$OUT/k_o21.npz,$OUT/k_o22.npz,$OUT/k_o23.npz,$OUT/k_h22.npz,$OUT/k_h23.npz,$OUT/k_h24.npz"
T="$T,$OUT/k_sample.npz,$OUT/o21.npz,$OUT/o22.npz,$OUT/h22.npz,$OUT/h23.npz"
python learning/data/compare_rules.py "$T" detection/data/handmade_rules.json "$OUT/default_rules.json"

#!/bin/sh
# Reproduces detection/data/default_rules.json (the shipped default rule base) and its
# comparison with the hand-made rules on fresh seeds. Run from the project root with the dev
# venv's qftrack on PATH; OUT defaults to /tmp/qftrack_default_rules. ~25 CPU-minutes.
#   examples: made the way the pipeline (qftrack track) sees segments: KISS-ICP poses, every
#             candidate segment (--min-points 1), complete temporal patterns only (every
#             lag λ = 1..Λ, the default of qftrack examples), summary window w0 = 0 (the
#             default: a static leg's sway shows only at w = 0; the GA seeds its rules at
#             window 0 and mutates the window, and each rule carries its own window to the
#             detector, whose default_window is used only for the summary values it reports)
#   training: simulated office seeds 11-15 (every 2nd frame), hall seeds 12-15 (every 6th)
#   learning: TAW+S, GA seed 0, the paper's population 200 and 100 iterations, Eq. 18-
#             consistent F_s seeds (the default), inference threshold 1e-3 in the GA's
#             fitness_pop and the +S subset selection; the shipped file then infers with
#             min_psi 0 (the paper's inference)
#   test:     fresh seeds office 21-23, hall 22-24 (every 4th frame), the sample run's scene
#             (hall seed 2026, 20 s); and the learning engineer's sets (office 21/22 truth poses,
#             hall 22/23 wheel odometry, >= 3 points)
set -e
OUT=${1:-/tmp/qftrack_default_rules}
mkdir -p "$OUT"
K="--odometry kiss --min-points 1"
for s in 11 12 13 14 15; do qftrack examples sim:office:$s --stride 2 $K --w0 0 --out "$OUT/k0_o$s.npz"; done
for s in 12 13 14 15; do qftrack examples sim:hall:$s --stride 6 $K --w0 0 --out "$OUT/k0_h$s.npz"; done
qftrack learn "$OUT"/k0_o11.npz "$OUT"/k0_o12.npz "$OUT"/k0_o13.npz "$OUT"/k0_o14.npz \
    "$OUT"/k0_o15.npz "$OUT"/k0_h12.npz "$OUT"/k0_h13.npz "$OUT"/k0_h14.npz "$OUT"/k0_h15.npz \
    --method TAW+S --seed 0 --min-psi 1e-3 --population 200 --out "$OUT/learned_1e-3.json"
python -c "import sys; from detection.rules import load_rules, save_rules; b = load_rules(sys.argv[1]); b.min_psi = 0.0; save_rules(sys.argv[2], b)" "$OUT/learned_1e-3.json" "$OUT/default_rules.json"
# fresh test sets (the summary window does not matter for testing)
for s in 21 22 23; do qftrack examples sim:office:$s $K --out "$OUT/k_o$s.npz"; done
for s in 22 23 24; do qftrack examples sim:hall:$s --stride 4 $K --out "$OUT/k_h$s.npz"; done
qftrack examples sim:hall:2026:20 $K --out "$OUT/k_sample.npz"
for s in 21 22; do qftrack examples sim:office:$s --out "$OUT/o$s.npz"; done
for s in 22 23; do qftrack examples sim:hall:$s --stride 4 --odometry wheel --out "$OUT/h$s.npz"; done
T="$OUT/k_o21.npz,$OUT/k_o22.npz,$OUT/k_o23.npz,$OUT/k_h22.npz,$OUT/k_h23.npz,$OUT/k_h24.npz"
T="$T,$OUT/k_sample.npz,$OUT/o21.npz,$OUT/o22.npz,$OUT/h22.npz,$OUT/h23.npz"
python learning/data/compare_rules.py "$T" detection/data/handmade_rules.json "$OUT/default_rules.json"

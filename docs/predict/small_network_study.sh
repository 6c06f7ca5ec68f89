#!/usr/bin/env bash
# Issue 14 (predictor 2 ms): what a smaller T-LSTMa costs in accuracy. Trains the shipped
# recipe (retrain_robust.sh: 18 noisy + 18 clean recordings with 15 % off-centre lane
# keepers, targets from the noise-free twins, fixed epoch caps) with other network sizes, and
# evaluates it beside the shipped checkpoint per recording on the 4 held-out seeds
# 1001..1004 (clean; 0.05 m noise against the true displacement). Not shipped: DESIGN fixes
# encoder 64 / decoder 128 (docs/predict/README.md, "A smaller network").
#
#   bash docs/predict/small_network_study.sh [WORK_DIR] [SIZES]
#
# SIZES default decoder_size=64,encoder_size=32. WORK_DIR (default out/small) gets truth/,
# train/, test_clean/, test_noisy/, models/ and eval_*.json.
set -euo pipefail
WORK=${1:-out/small}
SIZES=${2:-decoder_size=64,encoder_size=32}
RR=${REACH_RISK:-.venv/bin/reach-risk}
mkdir -p "$WORK/models" "$WORK/test_clean" "$WORK/test_noisy"
bash "$(dirname "$0")/robust_training_data.sh" "$WORK"
for i in 1 2 3 4; do
  "$RR" simulate traffic --duration 120 --seed $((1000 + i)) --recording $((50 + i)) \
    --out "$WORK/test_clean" --json > /dev/null
  "$RR" simulate traffic --duration 120 --seed $((1000 + i)) --recording $((50 + i)) \
    --noise --noise-sigma 0.05 --out "$WORK/test_noisy" --json > /dev/null
done
"$RR" predict train --data "$WORK/train" --truth-data "$WORK/truth" --out "$WORK/models" \
  --models tlstma --val-fraction 0.25 --max-samples-per-recording 1500 --time-budget-min 0 \
  --epochs stage1=15,tlstma=16 --seed 0 --threads 1 --no-progress --network "$SIZES"
for which in shipped small; do
  dir=reach_risk_ros/data/models
  [[ $which == small ]] && dir="$WORK/models"
  "$RR" predict evaluate --data "$WORK/test_clean" --models-dir "$dir" --models tlstma \
    --per-recording --threads 1 --json > "$WORK/eval_${which}_clean.json"
  "$RR" predict evaluate --data "$WORK/test_noisy" --truth-data "$WORK/test_clean" \
    --models-dir "$dir" --models tlstma --per-recording --threads 1 --json \
    > "$WORK/eval_${which}_noisy.json"
done
"$RR" bench predictor --frames 200 --compare-sizes "$SIZES" --json > "$WORK/bench.json"
# Then (2026-12-21, not in the run above; the checkpoint in docs/predict/small_network/ carries it):
#   reach-risk predict calibrate --models-dir out/small/models --models tlstma --recordings 6 --threads 1
#   reach-risk predict calibration --models-dir out/small/models --models tlstma --schemes fitted \
#     [--noise-sigma 0.05] --out DIR --json

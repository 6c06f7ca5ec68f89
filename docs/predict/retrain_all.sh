#!/usr/bin/env bash
# Retrain every predictor from scratch on freshly simulated traffic and evaluate it on held-out
# simulated recordings: the one command behind the shipped checkpoints (docs/predict/README.md).
#
#   bash docs/predict/retrain_all.sh [WORK_DIR] [TIME_BUDGET_MIN]
#
# WORK_DIR (default ./out/predict) receives train/ (recordings 1..36, seeds 1..36, 120 s each),
# train_noisy/ (the same with tracking noise N(0, 0.05^2) m on the positions, `simulate traffic
# --noise`), test/ and test_noisy/ (recordings 51..54, seeds 1001..1004, 120 s each, never seen
# in training), models/ (the checkpoints) and evaluation*.md / evaluation*.json (clean and noisy
# test tracks). T-LSTMa and S-LSTMa are trained on train_noisy/ (issue 18: the models trained on
# noise-free positions fall apart on noisy tracks), T-LSTM, S-LSTM, CA and CV on train/. Copy
# models/*.pt to reach_risk_ros/data/models/ to ship them, then refit the calibration (`reach-risk
# predict calibrate --noise-sigma 0.05`). TIME_BUDGET_MIN (default 40) bounds the training of all
# models together (half for each group: both have a stage 1 and two motion networks); a budget
# of 0 trains without a time limit (stops on patience / 40 epochs): slower, but a rerun gives the
# same weights; reproduce_shipped.sh retrains the shipped checkpoints exactly.
set -euo pipefail
WORK=${1:-out/predict}
BUDGET=${2:-40}
RR=${REACH_RISK:-.venv/bin/reach-risk}
NOISE=(--noise --noise-sigma 0.05)
HALF=$(awk -v b="$BUDGET" 'BEGIN { print b / 2 }')
mkdir -p "$WORK/train" "$WORK/train_noisy" "$WORK/test" "$WORK/test_noisy" "$WORK/models"
for i in $(seq 1 36); do
  "$RR" simulate traffic --duration 120 --seed "$i" --recording "$i" --out "$WORK/train" --json
  "$RR" simulate traffic --duration 120 --seed "$i" --recording "$i" "${NOISE[@]}" \
    --out "$WORK/train_noisy" --json
done
for i in 1 2 3 4; do
  "$RR" simulate traffic --duration 120 --seed $((1000 + i)) --recording $((50 + i)) \
    --out "$WORK/test" --json
  "$RR" simulate traffic --duration 120 --seed $((1000 + i)) --recording $((50 + i)) \
    "${NOISE[@]}" --out "$WORK/test_noisy" --json
done
common=(--out "$WORK/models" --val-fraction 0.25 --max-samples-per-recording 1500 --seed 0
        --time-budget-min "$HALF")
"$RR" predict train --data "$WORK/train" --models tlstm,slstm,ca,cv "${common[@]}"
"$RR" predict train --data "$WORK/train_noisy" --models tlstma,slstma "${common[@]}"
for set in test test_noisy; do  # pooled tables (paper Tables 2, 3), then the spread per seed
  suffix=${set#test}
  "$RR" predict evaluate --data "$WORK/$set" --models-dir "$WORK/models" \
    | tee "$WORK/evaluation$suffix.md"
  "$RR" predict evaluate --data "$WORK/$set" --models-dir "$WORK/models" --json \
    > "$WORK/evaluation$suffix.json"
  "$RR" predict evaluate --data "$WORK/$set" --models-dir "$WORK/models" --per-recording \
    | tee "$WORK/evaluation${suffix}_spread.md"
done

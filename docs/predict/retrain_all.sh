#!/usr/bin/env bash
# Retrain every predictor from scratch on freshly simulated traffic and evaluate it on held-out
# simulated recordings: the one command behind the shipped checkpoints (docs/predict/README.md).
#
#   bash docs/predict/retrain_all.sh [WORK_DIR] [TIME_BUDGET_MIN]
#
# WORK_DIR (default ./out/predict) receives train/ (recordings 1..36, seeds 1..36, 120 s each),
# test/ (recordings 51..54, seeds 1001..1004, 120 s each, never seen in training), models/ (the
# checkpoints) and evaluation.md / evaluation.json. Copy models/*.pt to reach_risk_ros/data/models/
# to ship them. TIME_BUDGET_MIN (default 40) bounds the training of all models together; with
# the simulation and evaluation the whole run stays within 60 minutes on 2 CPU cores. A budget
# of 0 trains without a time limit (stops on patience / 40 epochs): slower, but a rerun gives the
# same weights; reproduce_shipped.sh retrains the shipped checkpoints exactly.
set -euo pipefail
WORK=${1:-out/predict}
BUDGET=${2:-40}
RR=${REACH_RISK:-.venv/bin/reach-risk}
mkdir -p "$WORK/train" "$WORK/test" "$WORK/models"
for i in $(seq 1 36); do
  "$RR" simulate traffic --duration 120 --seed "$i" --recording "$i" --out "$WORK/train" --json
done
for i in 1 2 3 4; do
  "$RR" simulate traffic --duration 120 --seed $((1000 + i)) --recording $((50 + i)) \
    --out "$WORK/test" --json
done
"$RR" predict train --data "$WORK/train" --out "$WORK/models" --val-fraction 0.25 \
  --max-samples-per-recording 1500 --time-budget-min "$BUDGET" --seed 0
"$RR" predict evaluate --data "$WORK/test" --models-dir "$WORK/models" | tee "$WORK/evaluation.md"
"$RR" predict evaluate --data "$WORK/test" --models-dir "$WORK/models" --json \
  > "$WORK/evaluation.json"

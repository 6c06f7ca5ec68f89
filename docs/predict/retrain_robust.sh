#!/usr/bin/env bash
# Retrain the shipped T-LSTMa of issue 18 (noisy / clean tracks with off-centre lane keepers,
# trained against the true displacements), calibrate it and compare it with the shipped one.
#
#   bash docs/predict/retrain_robust.sh [WORK_DIR]
#
# WORK_DIR (default ./out/robust) receives truth/ (seeds 1..36, 120 s, recording ids 1..36,
# 15 % off-centre lane keepers, noise-free), train/ (the same traffic; odd seeds with 0.05 m
# position noise, even seeds the noise-free copies) and models/. No time budget and the
# recorded epoch caps, so a rerun gives the same weights (one torch thread, same machine);
# `predict compare` then prints the largest weight difference to the shipped checkpoint. The
# calibration is fitted on the 6 clean calibration recordings (seeds 2001..2006; the helper's
# first fit used 3: worst miss 5.5 pp held-out, refitted on 6: 4.7 pp). Measured
# (docs/predict/README.md, "Fourth try"): 7.4 min of simulation, 11.7 min of training.
set -euo pipefail
WORK=${1:-out/robust}
RR=${REACH_RISK:-.venv/bin/reach-risk}
mkdir -p "$WORK/models"
bash "$(dirname "$0")/robust_training_data.sh" "$WORK"
"$RR" predict train --data "$WORK/train" --truth-data "$WORK/truth" --out "$WORK/models" \
  --models tlstma --val-fraction 0.25 --max-samples-per-recording 1500 --time-budget-min 0 \
  --epochs stage1=15,tlstma=16 --seed 0 --threads 1 --no-progress
"$RR" predict calibrate --models-dir "$WORK/models" --models tlstma --recordings 6 --threads 1 \
  --no-progress
"$RR" predict compare "$WORK/models" --models tlstma

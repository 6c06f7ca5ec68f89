#!/usr/bin/env bash
# The training data of the shipped T-LSTMa (issue 18), used by retrain_robust.sh and
# small_network_study.sh: WORK_DIR/truth/ (seeds 1..36, 120 s, recording ids 1..36, 15 %
# off-centre lane keepers, noise-free) and WORK_DIR/train/ (the same traffic; odd seeds with
# 0.05 m position noise, even seeds the noise-free copies).
#
#   bash docs/predict/robust_training_data.sh WORK_DIR
set -euo pipefail
WORK=$1
RR=${REACH_RISK:-.venv/bin/reach-risk}
mkdir -p "$WORK/truth" "$WORK/train"
for i in $(seq 1 36); do
  "$RR" simulate traffic --duration 120 --seed "$i" --recording "$i" --offcentre-share 0.15 \
    --out "$WORK/truth" --json > /dev/null
  if (( i % 2 == 1 )); then
    "$RR" simulate traffic --duration 120 --seed "$i" --recording "$i" --offcentre-share 0.15 \
      --noise --noise-sigma 0.05 --out "$WORK/train" --json > /dev/null
  else
    cp "$WORK/truth/$(printf %02d "$i")_"* "$WORK/train/"
  fi
done

#!/usr/bin/env bash
# Retrain the shipped checkpoints exactly: the recordings of retrain_all.sh, no time limit and
# each training stage capped at the epochs the shipped checkpoints' info records (stage 1: 22,
# T-LSTMa: 14, S-LSTM: 24, both cut by the shipped run's time budget; S-LSTMa and T-LSTM
# stopped on patience after 16). Then `reach-risk predict compare` against the shipped ones:
# exit status 0 only if every model's weights are identical (docs/predict/README.md).
#
#   bash docs/predict/reproduce_shipped.sh [WORK_DIR] [MODELS]
#
# MODELS (default slstma,tlstm,slstm,ca,cv). The shipped T-LSTMa is since issue 18 another
# procedure: docs/predict/retrain_robust.sh; "tlstma" here retrains the previous, clean-trained
# T-LSTMa (commit fba8295), so its comparison with the shipped one now fails.
set -euo pipefail
WORK=${1:-out/reproduce}
MODELS=${2:-slstma,tlstm,slstm,ca,cv}
RR=${REACH_RISK:-.venv/bin/reach-risk}
mkdir -p "$WORK/train" "$WORK/models"
for i in $(seq 1 36); do
  "$RR" simulate traffic --duration 120 --seed "$i" --recording "$i" --out "$WORK/train" --json \
    > /dev/null
done
caps=()
for kind in ${MODELS//,/ }; do
  case "$kind" in
    tlstma) caps+=(tlstma=14) ;;
    slstma) caps+=(slstma=16) ;;
    tlstm) caps+=(tlstm=16) ;;
    slstm) caps+=(slstm=24) ;;
  esac
done
case ",$MODELS," in *,tlstma,*|*,tlstm,*) caps+=(stage1=22) ;; esac  # the two-stage models
EPOCHS=$(IFS=,; echo "${caps[*]:-}")
"$RR" predict train --data "$WORK/train" --out "$WORK/models" --models "$MODELS" \
  --val-fraction 0.25 --max-samples-per-recording 1500 --time-budget-min 0 \
  --epochs "$EPOCHS" --seed 0
"$RR" predict compare "$WORK/models" --models "$MODELS"

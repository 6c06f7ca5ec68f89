#!/usr/bin/env bash
# Retrain the shipped checkpoints exactly (docs/predict/README.md): the recordings of
# retrain_all.sh, no time limit and each training stage capped at the epochs the shipped
# checkpoints' info records, then `reach-risk predict compare` against the shipped ones: exit
# status 0 only if every model's weights are identical.
#
#   bash docs/predict/reproduce_shipped.sh [WORK_DIR] [MODELS]
#
# T-LSTMa and S-LSTMa (issue 18) are trained on the 36 training recordings with tracking noise
# N(0, 0.05^2) m on the positions (`simulate traffic --noise`), without a time limit and with
# the caps of the shipped run (2026-12-17): stage 1 stopped on patience after 15 epochs (best 9),
# T-LSTMa and S-LSTMa ran their cap of 16 (best epoch 14 both). T-LSTM, S-LSTM, CA and CV are
# the noise-free run of 2026-12-13 (stage 1: 22, T-LSTM: 16, S-LSTM: 24, cut by that run's time
# budget or patience). The calibration stored in tlstma.pt / slstma.pt is refitted separately
# (`predict calibrate --noise-sigma 0.05`) and does not enter `predict compare`.
#
# MODELS (default tlstma,slstma,tlstm,slstm,ca,cv): e.g. "tlstma" alone.
set -euo pipefail
WORK=${1:-out/reproduce}
MODELS=${2:-tlstma,slstma,tlstm,slstm,ca,cv}
RR=${REACH_RISK:-.venv/bin/reach-risk}
NOISE_SIGMA=0.05
clean=() noisy=() clean_caps=() noisy_caps=()
for kind in ${MODELS//,/ }; do
  case "$kind" in
    tlstma) noisy+=(tlstma) noisy_caps+=(tlstma=16) ;;
    slstma) noisy+=(slstma) noisy_caps+=(slstma=16) ;;
    tlstm) clean+=(tlstm) clean_caps+=(tlstm=16) ;;
    slstm) clean+=(slstm) clean_caps+=(slstm=24) ;;
    ca|cv) clean+=("$kind") ;;
    *) echo "unknown model kind: $kind" >&2; exit 2 ;;
  esac
done
case " ${noisy[*]:-} " in *" tlstma "*) noisy_caps+=(stage1=15) ;; esac
case " ${clean[*]:-} " in *" tlstm "*) clean_caps+=(stage1=22) ;; esac  # separate stage 1s
train() {  # train DATA_DIR KINDS CAPS
  "$RR" predict train --data "$1" --out "$WORK/models" --models "$2" \
    --val-fraction 0.25 --max-samples-per-recording 1500 --time-budget-min 0 \
    --epochs "$3" --seed 0 --threads 1
}
mkdir -p "$WORK/models"
if [ ${#clean[@]} -gt 0 ]; then
  mkdir -p "$WORK/train"
  for i in $(seq 1 36); do
    "$RR" simulate traffic --duration 120 --seed "$i" --recording "$i" --out "$WORK/train" \
      --json > /dev/null
  done
  train "$WORK/train" "$(IFS=,; echo "${clean[*]}")" "$(IFS=,; echo "${clean_caps[*]:-}")"
fi
if [ ${#noisy[@]} -gt 0 ]; then
  mkdir -p "$WORK/train_noisy"
  for i in $(seq 1 36); do
    "$RR" simulate traffic --duration 120 --seed "$i" --recording "$i" --noise \
      --noise-sigma "$NOISE_SIGMA" --out "$WORK/train_noisy" --json > /dev/null
  done
  train "$WORK/train_noisy" "$(IFS=,; echo "${noisy[*]}")" "$(IFS=,; echo "${noisy_caps[*]}")"
fi
"$RR" predict compare "$WORK/models" --models "$MODELS"

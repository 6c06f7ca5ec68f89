#!/usr/bin/env bash
# Regenerate every regression bag in bags/ byte for byte (see bags/README.md).
# Run from the repository root; REACH_RISK defaults to .venv/bin/reach-risk.
set -euo pipefail
RR=${REACH_RISK:-.venv/bin/reach-risk}
for vs in 25 25.2 27 28; do
  "$RR" simulate cutin --ve 30 --vs "$vs" --out "/tmp/rr_cutin_30_$vs" \
    --bag "bags/cutin_30_$vs" --force
done
"$RR" simulate traffic --duration 80 --seed 7 --road-length 2200 \
  --out /tmp/rr_highway_60s --bag bags/highway_60s --bag-duration 60 --max-distance 100 --force

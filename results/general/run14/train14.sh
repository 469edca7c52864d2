#!/usr/bin/env bash
# Run 14, one seed: run 11's configuration plus a clearance cost on speed near
# walls (2.0 at the 0.25 m training line at full speed, 0 at 0.45 m, times
# (v / v_max) ** 2). STEPS=180000, PORT=19000; stopped at 160k updates (stop160.sh).
PORT=${PORT:-19000} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --actor-arg=--rewards.clearance-penalty=2.0 --actor-arg=--rewards.clearance-distance=0.45 \
  --actor-arg=--rewards.clearance-speed-power=2 "${@:2}"

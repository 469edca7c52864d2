#!/usr/bin/env bash
# Run 20: run 17's configuration (run 11's plus the 15 x 15 map crop) with the
# frontier searches kept at the crash distance from walls
# (--frontier-clearance=0.25): the sectors, the field and the explored stop's
# cost see only blocks the robot can stand on, so a gap it cannot pass is no
# longer a way to a frontier. Run 19's end probe found the field pointing
# through such gaps in 6 of 31 stalled validation runs. Same budget as runs
# 17-19 (STEPS=110000). PORT 20800, + 10 per seed.
#   train20.sh SEED [more train flags ...]
set -euo pipefail
PORT=${PORT:-20800} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --actor-arg=--map-crop=15 --actor-arg=--frontier-clearance=0.25 "${@:2}"

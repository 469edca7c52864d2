#!/usr/bin/env bash
# Run 21: run 20's configuration (run 17's plus --frontier-clearance=0.25)
# with the oracle reward (--reward=oracle, Eq. 12: paid for the map seen).
# Run 18's oracle drove the shortest route of any reward (1.38 x frontier's
# on the test flats over two seeds, its seed 1 1.24 x) but stalled and
# crashed more; run 20's clearance closed the field's way through gaps the
# robot cannot pass and halved the env crashes. Does the clearance keep
# oracle's route and take out its crashes? Same budget as runs 17-20
# (STEPS=110000). PORT 21800, + 10 per seed.
#   train21.sh SEED [more train flags ...]
set -euo pipefail
PORT=${PORT:-21800} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --actor-arg=--map-crop=15 --actor-arg=--frontier-clearance=0.25 \
  --actor-arg=--reward=oracle "${@:2}"

#!/usr/bin/env bash
# Run 19: run 17's configuration (run 11's plus the 15 x 15 map crop) with the
# curiosity reward plus a map-gain term at the oracle's scale
# (--rewards.gain-mix=100: + 1 per percentage point of completeness gained).
# Run 18's oracle arm routed to frontier's completeness in 1.20 x frontier's
# path on validation, but stalled; curiosity stalls less. Same budget as
# runs 17 and 18 (STEPS=110000). PORT 19800, + 10 per seed.
#   train19.sh SEED [more train flags ...]
set -euo pipefail
PORT=${PORT:-19800} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --actor-arg=--map-crop=15 --actor-arg=--rewards.gain-mix=100 "${@:2}"

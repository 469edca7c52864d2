#!/usr/bin/env bash
# Run 18: run 17's configuration (run 11's plus the 15 x 15 map crop) with
# one change, seed 0 of each; the same budget as run 17 (STEPS=110000):
#   train18.sh SEED oracle    # the reward paid for map seen (--reward=oracle, Eq. 12)
#   train18.sh SEED infogain  # the entropy drop of the map (--reward=infogain, Eq. 13)
#   train18.sh SEED sparse    # only the 99 % bonus and the crash (--reward=sparse, Eq. 11)
#   train18.sh SEED bonus     # curiosity kept, the 99 % bonus at 200 instead of 50
# PORT 19400 / 19600 / 19700 / 19500, + 10 per seed.
set -euo pipefail
SEED=$1 ARM=$2
case "$ARM" in
  oracle) PORT=${PORT:-19400} EXTRA=(--actor-arg=--reward=oracle) ;;
  infogain) PORT=${PORT:-19600} EXTRA=(--actor-arg=--reward=infogain) ;;
  sparse) PORT=${PORT:-19700} EXTRA=(--actor-arg=--reward=sparse) ;;
  bonus) PORT=${PORT:-19500} EXTRA=(--actor-arg=--rewards.completed-bonus=200) ;;
  *) echo "usage: $0 SEED oracle|infogain|sparse|bonus" >&2; exit 2 ;;
esac
PORT=$PORT exec "$(dirname "$0")/../../../scripts/train_general.sh" "$SEED" "$ARM/s$SEED" \
  --actor-arg=--map-crop=15 "${EXTRA[@]}" "${@:3}"

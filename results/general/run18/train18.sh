#!/usr/bin/env bash
# Run 18 (two pilots of seed 0): where does run 17's long path come from?
# Run 17's configuration (run 11's plus the 15 x 15 map crop) with one change:
#   train18.sh SEED oracle   # the reward paid for map seen (--reward=oracle, Eq. 12)
#   train18.sh SEED bonus    # curiosity kept, the 99 % bonus at 200 instead of 50
# STEPS=110000; PORT 19400 (oracle) and 19500 (bonus), + 10 per seed.
set -euo pipefail
SEED=$1 ARM=$2
case "$ARM" in
  oracle) PORT=${PORT:-19400} EXTRA=(--actor-arg=--reward=oracle) ;;
  bonus) PORT=${PORT:-19500} EXTRA=(--actor-arg=--rewards.completed-bonus=200) ;;
  *) echo "usage: $0 SEED oracle|bonus" >&2; exit 2 ;;
esac
PORT=$PORT exec "$(dirname "$0")/../../../scripts/train_general.sh" "$SEED" "$ARM/s$SEED" \
  --actor-arg=--map-crop=15 "${EXTRA[@]}" "${@:3}"

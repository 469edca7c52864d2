#!/usr/bin/env bash
# Run 22 (issue 17, item 6): the reward comparison under the shipped
# configuration. Runs 20 and 21 trained curiosity and oracle with the frontier
# clearance (--frontier-clearance=0.25); run 18's infogain and sparse seeds had
# none. This is run 18's command for those two arms with the clearance added
# (budget STEPS=110000, as run 18):
#   train22.sh SEED infogain  # the entropy drop of the map (--reward=infogain, Eq. 13)
#   train22.sh SEED sparse    # only the 99 % bonus and the crash (--reward=sparse, Eq. 11)
# PORT 22600 / 22700, + 10 per seed.
set -euo pipefail
SEED=$1 ARM=$2
case "$ARM" in
  infogain) PORT=${PORT:-22600} ;;
  sparse) PORT=${PORT:-22700} ;;
  *) echo "usage: $0 SEED infogain|sparse [more train flags ...]" >&2; exit 2 ;;
esac
PORT=$PORT exec "$(dirname "$0")/../run18/train18.sh" "$SEED" "$ARM" \
  --actor-arg=--frontier-clearance=0.25 "${@:3}"

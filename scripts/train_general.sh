#!/usr/bin/env bash
# One seed of issue 17's current configuration (run 11: run 10's guide kept on,
# plus training episodes that end 30 actions after the map has no reachable
# frontier), trained across the procedural flats.
#
#   scripts/train_general.sh SEED OUT [more train flags ...]
#
# Flags after OUT come last, so a repeated --actor-arg overrides the one here
# (run 12: --actor-arg=--crash-distance=0.30). STEPS (180000) and PORT (18700;
# seed s uses PORT + 10 s) come from the environment; --resume goes on with OUT.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 SEED OUT [more train flags ...]" >&2
  exit 2
fi
SEED=$1 OUT=$2
shift 2
curiosity-mapper train --local --actors 2 --world flat:train --start random \
  --steps "${STEPS:-180000}" --seed "$SEED" --out "$OUT" --port $((${PORT:-18700} + 10 * SEED)) \
  --actor-arg=--slam=truth --actor-arg=--noise.decay-until-version=2000 \
  --actor-arg=--frontier-sectors=8 --actor-arg=--frontier-field=8 \
  --actor-arg=--completeness-goal=0.99 --actor-arg=--crash-distance=0.25 \
  --actor-arg=--guide.probability=0.5 --actor-arg=--guide.until-version=10000 \
  --actor-arg=--explored-stop=30 \
  --learner-arg=--ddpg.hidden=256 --learner-arg=--policy-every=10000 "$@"

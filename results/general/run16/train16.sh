#!/usr/bin/env bash
# Run 16, one seed: run 11's configuration with TD3's clipped double Q
# (--ddpg.twin-critics: two critics, the TD target takes the smaller; no target
# smoothing, no policy delay). STEPS=130000, PORT=19200.
PORT=${PORT:-19200} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --learner-arg=--ddpg.twin-critics "${@:2}"

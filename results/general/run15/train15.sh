#!/usr/bin/env bash
# Run 15, one seed: run 11's configuration with the frontier field's wall cost
# tapered over 2 rings of 0.2 m blocks instead of 1 (--frontier-field-margin=2:
# 3x next to a wall, 2x one block further in). STEPS=140000, PORT=19100.
PORT=${PORT:-19100} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --actor-arg=--frontier-field-margin=2 "${@:2}"

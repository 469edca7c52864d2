#!/usr/bin/env bash
# Run 12, one seed: run 11's configuration with the training crash line at 0.30 m
# instead of 0.25 m (the test line stays 0.20 m). STEPS=180000, PORT=18900.
PORT=${PORT:-18900} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --actor-arg=--crash-distance=0.30 "${@:2}"

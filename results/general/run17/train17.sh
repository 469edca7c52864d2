#!/usr/bin/env bash
# Run 17 (pilot), one seed: run 11's configuration plus the egocentric map crop
# (--map-crop=15: 15 x 15 squares of 0.1 m around the robot, turned with its
# heading; 225 more observation values). STEPS=120000, PORT=19300.
PORT=${PORT:-19300} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --actor-arg=--map-crop=15 "${@:2}"

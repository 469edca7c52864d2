#!/usr/bin/env bash
# Run 13, one seed: run 11's configuration with a crash penalty of -25 instead of
# -10. STEPS=180000, PORT=19100; stopped with SIGINT at 140k updates.
PORT=${PORT:-19100} exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" \
  --actor-arg=--rewards.crash-penalty=-25 "${@:2}"

#!/usr/bin/env bash
# Run 11, one seed: scripts/train_general.sh is its configuration (first sitting
# STEPS=170000; the second: STEPS=75000 and --resume, stopped with SIGINT at 230k).
exec "$(dirname "$0")/../../../scripts/train_general.sh" "$1" "s$1" "${@:2}"

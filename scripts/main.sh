#!/usr/bin/env bash
# The README's main command: bootstrap .venv, then a short local run of the
# whole system (router, SLAM service, learner and two actors as processes over
# Zenoh on loopback), and a demo episode picture. Extra arguments go to train.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/bootstrap.sh
source "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
# runs/quickstart is this script's scratch run: each call starts it afresh
# (train itself would keep the old one under runs/quickstart/previous/).
rm -rf runs/quickstart
curiosity-mapper train --local --actors 2 --episodes 6 --world env1 --out runs/quickstart \
    --learner-arg=--replay.min-size=200 --json "$@"
curiosity-mapper demo --world env1 --out runs/quickstart --json
echo "pictures: runs/quickstart/curves.png (training curves), runs/quickstart/demo_env1.png" >&2

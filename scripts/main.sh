#!/usr/bin/env bash
# The README's main command: bootstrap .venv, then a short local run of the
# whole system (router, SLAM service, learner and two actors as processes over
# Zenoh on loopback), an evaluation of what it learned on the unseen env2 (the
# RBPF in the loop), a demo episode picture, and the two shipped general
# explorers (results/policies/curiosity_general.pt, oracle_general.pt), each on
# env3, a flat they never trained on.
# Extra arguments go to train (e.g. --set run.episodes=10).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/bootstrap.sh
source "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
# runs/quickstart is this script's scratch run: each call starts it afresh
# (train itself would keep the old one under runs/quickstart/previous/).
rm -rf runs/quickstart && mkdir -p runs
curiosity-mapper train --local --config quickstart --json "$@" | tee runs/quickstart.train.json
checkpoint="$(tail -n 1 runs/quickstart.train.json | python -c 'import json, sys; print(json.load(sys.stdin)["checkpoint"])')"
mv runs/quickstart.train.json runs/quickstart/train.json
curiosity-mapper evaluate --policy "$checkpoint" --world env2 --starts 1 --runs 1 \
    --max-actions 150 --out runs/quickstart/eval --json
curiosity-mapper demo --world env1 --out runs/quickstart --json
# The shipped explorers trained across generated flats, on env3, a flat
# they never saw, with the RBPF in the loop.
for explorer in curiosity_general oracle_general; do
  curiosity-mapper evaluate --policy "results/policies/$explorer.pt" --world env3 \
      --starts 1 --runs 1 --out runs/quickstart/general --json
done
echo "pictures: runs/quickstart/curves.png (training curves), runs/quickstart/eval/ (the" \
    "learned policy on env2), runs/quickstart/demo_env1.png, runs/quickstart/general/ (the" \
    "shipped general explorers on env3)" >&2

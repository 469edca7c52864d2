#!/usr/bin/env bash
# The README's main command: bootstrap .venv, then run the short demo that
# exists today (one exploration episode on env1 with known-pose mapping) and
# write its picture under runs/demo/. Extra arguments go to the demo.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/bootstrap.sh
source "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
curiosity-mapper bench env --steps 20000 --json
curiosity-mapper demo --world env1 --out runs/demo --json "$@"
echo "picture: runs/demo/demo_env1.png" >&2

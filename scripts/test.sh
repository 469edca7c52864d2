#!/usr/bin/env bash
# The README's test command: bootstrap .venv, lint, build the docs site, then run the
# whole test suite.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/bootstrap.sh
source "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
ruff check .
ruff format --check .
# The docs site (mkdocs.yml): --strict fails on a broken link or reference.
NO_MKDOCS_2_WARNING=1 mkdocs build --strict -q
# Two workers (PYTEST_WORKERS; 0 runs in this process): most of the suite's wall
# time is end-to-end tests waiting on the processes they started. loadscope keeps
# a module's tests, and its module fixtures, on one worker.
exec python -m pytest -n "${PYTEST_WORKERS:-2}" --dist loadscope "$@"

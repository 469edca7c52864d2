#!/usr/bin/env bash
# Creates .venv when missing and installs the project into it (editable, with dev
# tools). Sourced by scripts/main.sh and scripts/test.sh; safe to run repeatedly:
# it reinstalls only when pyproject.toml changed since the last install.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3}"
STAMP="$VENV/.bootstrap-stamp"

if [ ! -x "$VENV/bin/python" ]; then
  echo "[bootstrap] creating $VENV" >&2
  "$PY" -m venv "$VENV"
fi
want="$(sha256sum "$ROOT/pyproject.toml" | cut -d' ' -f1)"
have="$(cat "$STAMP" 2>/dev/null || true)"
if [ "$want" != "$have" ]; then
  echo "[bootstrap] installing curiosity-mapper and its dependencies" >&2
  # torch first and pinned, so nothing later can resolve an unpinned (CUDA) build.
  # TORCH_INDEX_URL may point at a CPU-only wheel index on machines without a
  # local CPU wheel; here pip's find-links already holds torch 2.13.0+cpu.
  "$VENV/bin/python" -m pip install -q ${TORCH_INDEX_URL:+--index-url "$TORCH_INDEX_URL"} "torch==2.13.0"
  "$VENV/bin/python" -m pip install -q -e "$ROOT[dev]"
  if "$VENV/bin/python" -c "import sys, torch; sys.exit(0 if torch.version.cuda is None else 1)"; then
    :
  else
    echo "[bootstrap] WARNING: the installed torch is a CUDA build; set TORCH_INDEX_URL to a CPU wheel index and delete .venv" >&2
  fi
  echo "$want" > "$STAMP"
fi
export PATH="$VENV/bin:$PATH"

#!/usr/bin/env bash
# Creates or refreshes the project's virtual environment in .venv/ (idempotent, quick when current).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
stamp=.venv/.installed
want=$(cat pyproject.toml | sha256sum | cut -d' ' -f1)
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $PY" >&2
  "$PY" -m venv .venv
fi
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing the project and its dependencies into .venv (first run takes a few minutes)" >&2
  # pip's notes about package locations this machine does not have are noise: filtered out, as is
  # setuptools' generic note on editable installs (the project is meant to be installed editable)
  export PYTHONWARNINGS="ignore:Editable installation"
  .venv/bin/python -m pip install --quiet --upgrade pip 2>&1 | { grep -v "^WARNING: Location 'file:" || true; } >&2
  .venv/bin/python -m pip install --quiet -e '.[dev]' 2>&1 | { grep -v "^WARNING: Location 'file:" || true; } >&2
  echo "$want" > "$stamp"
fi

#!/usr/bin/env bash
# The project's test command: lint, the layers contract, type-check and the whole pytest suite,
# in .venv/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
PY=.venv/bin/python
echo "== ruff" && $PY -m ruff check . && $PY -m ruff format --check .
echo "== import-linter" && .venv/bin/lint-imports --no-cache
echo "== mypy" && $PY -m mypy schemas rmae robot sim_plant bus hw_gateway services launcher experiments bench cli
echo "== pytest"
set +e
$PY -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then echo "pytest collected no tests: failing" >&2; exit 1; fi
exit "$rc"

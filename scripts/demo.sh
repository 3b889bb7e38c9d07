#!/usr/bin/env bash
# The project's main job: the whole system on the simulated elbow, through a rupture and recovery.
# Extra arguments go to `rmae demo` (e.g. --robot arm5 --rupture 9:a@60).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
exec .venv/bin/rmae demo --robot elbow1 --lockstep --out runs/demo "$@"

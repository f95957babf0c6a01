#!/usr/bin/env bash
# The main job end to end on the bundled default scenario.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SQAM_EXTRAS="${SQAM_EXTRAS:-baselines}" bash "$ROOT/scripts/setup_env.sh"
cd "$ROOT"
exec "$ROOT/.venv/bin/sqam" run config/scenarios/lab.yaml --out "${1:-out/lab}" --animate --html --mcap

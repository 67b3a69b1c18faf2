#!/usr/bin/env bash
# Run the test suite (bootstraps .venv first). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
# shellcheck disable=SC1091
. "${MADREP_VENV:-.venv}/bin/activate"
export MPLBACKEND=Agg
exec python -m pytest -n "${MADREP_TEST_WORKERS:-2}" --durations=15 "$@"

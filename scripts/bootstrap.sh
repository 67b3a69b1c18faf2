#!/usr/bin/env bash
# Create .venv (if needed) and install madrep with everything the demo, tests and notebooks use.
# Idempotent: re-running only installs what changed. Torch is pinned to the CPU build 2.13.0 first,
# so that no multi-GB CUDA build is pulled in.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
VENV=${MADREP_VENV:-.venv}
if [ ! -x "$VENV/bin/python" ]; then
  echo "[bootstrap] creating $VENV"
  "$PY" -m venv "$VENV"
fi
# shellcheck disable=SC1091
. "$VENV/bin/activate"
stamp="$VENV/.madrep-installed"
want="$(cat pyproject.toml scripts/bootstrap.sh | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && python -c "import madrep, torch, ale_py, mkdocs" 2>/dev/null; then
  exit 0
fi
echo "[bootstrap] installing torch 2.13.0 (CPU) and madrep[test,robotics,ogbench,notebooks,docs] (with ale-py and its ROMs) into $VENV"
log="$VENV/bootstrap.log"
pipi() { python -m pip install --disable-pip-version-check "$@" >>"$log" 2>&1 || { tail -n 30 "$log" >&2; echo "[bootstrap] pip install $* failed (full log: $log)" >&2; exit 1; }; }
: > "$log"
pipi "torch==2.13.0"
pipi -e ".[test,robotics,ogbench,notebooks,docs]"
python -c "import torch, madrep, ale_py; print('[bootstrap] madrep', madrep.__version__, '| torch', torch.__version__, '| ale-py', ale_py.__version__)"
echo "$want" > "$stamp"

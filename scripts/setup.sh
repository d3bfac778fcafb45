#!/usr/bin/env bash
# Create .venv and install the project with its test extras and the optional tool extras
# (mdf: can.mf4 recordings; sweep: Dask cluster sweeps; dbc: brdct dbc export; compiled: brdct compile). Idempotent; used by demo.sh and test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
stamp=.venv/.brdct-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    .venv/bin/python -m pip install -q --upgrade pip >/dev/null
    .venv/bin/python -m pip install -q -e '.[dev,mdf,sweep,dbc,diag,compiled]'
    touch "$stamp"
fi

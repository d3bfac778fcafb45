#!/usr/bin/env bash
# The one-command demo (README): set up .venv, then run the bench demo -- plant and firmware as
# two processes over CAN (vcan0 if present, else the local brdct_unix stand-in): launch
# experiments, the up-shift, and the tie-up comparison on both benches, ending with the
# side-by-side table against the paper and the path of the report.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/brdct demo "$@"

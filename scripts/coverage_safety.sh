#!/usr/bin/env bash
# Line and branch coverage (coverage.py) of the safety code, the way opendbc measures its safety
# layer (issue 11 sec 6): the phase machine, the fault monitor, the actuator plausibility checks,
# the supervision stage, receive supervision and E2E. Runs the tests that exercise them, prints
# the per-file report with every uncovered line and branch, then lines % and branches % per file
# separately. The issue's threshold is on lines: exit 0 when every file is at >= FAIL_UNDER
# (default 95) % lines, 1 otherwise (or when a test fails). Branches are reported, not gated.
#
#   bash scripts/coverage_safety.sh            # ~2-4 min on this 2-core machine
#   FAIL_UNDER=90 bash scripts/coverage_safety.sh
set -uo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
FAIL_UNDER=${FAIL_UNDER:-95}
SAFETY="firmware_py/phases.py,firmware_py/fault_monitor.py,firmware_py/actuator_plausibility.py,firmware_py/supervision.py,brdct_common/rx_monitor.py,brdct_common/e2e.py,brdct_common/e2e_state_machine.py"
# every reported file is gated on lines (the issue: phase machine, fault monitor, receive
# supervision, E2E)
GATED="${SAFETY//,/ }"
TESTS=(tests/test_phases.py tests/test_phases_property.py tests/test_fault_monitor.py
       tests/test_actuator_plausibility.py tests/test_faults_property.py tests/test_rx_monitor.py
       tests/test_e2e.py tests/test_e2e_state_machine.py tests/test_codec_rx_paths.py)
DATA=$(mktemp -d)/.coverage
trap 'rm -rf "$(dirname "$DATA")"' EXIT
COVERAGE_FILE=$DATA "$PY" -m coverage run --branch --include="$SAFETY" \
    -m pytest -q -p no:cacheprovider -m "not vcan" "${TESTS[@]}" || { echo "coverage_safety: tests failed" >&2; exit 1; }
COVERAGE_FILE=$DATA "$PY" -m coverage report -m --include="$SAFETY"
COVERAGE_FILE=$DATA "$PY" -m coverage json -q --include="$SAFETY" -o "$(dirname "$DATA")/cov.json"
"$PY" - "$(dirname "$DATA")/cov.json" "$FAIL_UNDER" $GATED <<'EOF'
import json, sys
data = json.load(open(sys.argv[1]))
fail_under = float(sys.argv[2])
gated = set(sys.argv[3:])
bad = []
print(f"\n{'file':42s} {'lines':>12s} {'branches':>14s}  uncovered lines / partial branches")
for name, f in sorted(data["files"].items()):
    s = f["summary"]
    lines = 100.0 * s["covered_lines"] / max(1, s["num_statements"])
    br = 100.0 * s["covered_branches"] / max(1, s["num_branches"])
    miss = ",".join(str(n) for n in f["missing_lines"]) or "-"
    part = ",".join(f"{a}->{b}" for a, b in f.get("missing_branches", [])) or "-"
    print(f"{name:42s} {s['covered_lines']:4d}/{s['num_statements']:<4d}{lines:5.1f}% "
          f"{s['covered_branches']:4d}/{s['num_branches']:<4d}{br:5.1f}%  lines {miss}; branches {part}")
    if name in gated and lines < fail_under:
        bad.append(name)
missing = gated - set(data["files"])
if missing:  # a file no test imported at all is 0 %, not absent
    bad.extend(sorted(missing))
if bad:
    print(f"coverage_safety: FAIL: below {fail_under}% lines: {', '.join(bad)}", file=sys.stderr)
    sys.exit(1)
print(f"coverage_safety: OK: every file >= {fail_under}% lines (branches reported above)")
EOF

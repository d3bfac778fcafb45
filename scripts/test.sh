#!/usr/bin/env bash
# The test command (README, .ci/run): set up .venv, run the host test suite, then the
# vcan tests (two-process bench, UDS diagnostics) over real SocketCAN vcan0 -- natively if vcan0 exists, else inside
# ../shared/vcan-vm/run (a small VM with vcan), else say clearly that it was skipped.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || { echo "test.sh: setup failed" >&2; exit 1; }
PY=.venv/bin/python

run_pytest() {
    # pytest exits 5 when it collects nothing: that is a broken test selection, never a pass
    "$@"
    rc=$?
    if [ "$rc" -eq 5 ]; then
        echo "test.sh: pytest collected no tests for: $*" >&2
        return 1
    fi
    return "$rc"
}

# the VM helper lives in shared/ beside the checkout (../shared); BRDCT_VCAN_VM overrides
VM=${BRDCT_VCAN_VM:-}
if [ -z "$VM" ]; then
    d=$(pwd)
    while [ "$d" != "/" ]; do
        d=$(dirname "$d")
        if [ -f "$d/shared/vcan-vm/run" ]; then VM="$d/shared/vcan-vm/run"; break; fi
    done
fi
VM=${VM:-../shared/vcan-vm/run}

VCAN_TESTS=(tests/test_bench_e2e.py tests/test_uds_vcan.py)
vcan_job() {
    # lockstep over vcan: the VM's single TCG vCPU is slow but the run does not depend on speed
    if [ -e /sys/class/net/vcan0 ]; then
        run_pytest "$PY" -m pytest -m vcan -q -rs "${VCAN_TESTS[@]}"
    elif [ -f "$VM" ]; then
        bash "$VM" --setup-only || { echo "test.sh: vcan-vm setup failed" >&2; return 1; }
        run_pytest bash "$VM" --rw . --timeout 2700 -- "$PY" -m pytest -m vcan -q -rs "${VCAN_TESTS[@]}"
    else
        echo "test.sh: SKIPPED the vcan end-to-end test: no vcan0 on this host and no vcan-vm at $VM" >&2
        return 0
    fi
}

# The vcan job (a one-vCPU VM, ~6 min) runs beside the host suite (mostly one process): on the
# 2-core CI machine that saves its whole length. Its output is shown after the host suite's.
vcan_log=$(mktemp "${TMPDIR:-/tmp}/brdct-vcan.XXXXXX")
trap 'rm -f "$vcan_log"' EXIT
vcan_job >"$vcan_log" 2>&1 &
vcan_pid=$!

echo "== host tests (everything except the vcan end-to-end test)"
run_pytest "$PY" -m pytest -m "not vcan" -q
host_rc=$?

echo "== vcan tests over SocketCAN vcan0 (two-process bench, UDS), run beside the host tests"
wait "$vcan_pid"
vcan_rc=$?
cat "$vcan_log"

echo "== summary: host tests rc=$host_rc, vcan end-to-end rc=$vcan_rc"
[ "$host_rc" -eq 0 ] && [ "$vcan_rc" -eq 0 ]

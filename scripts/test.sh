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

echo "== host tests (everything except the vcan end-to-end test)"
run_pytest "$PY" -m pytest -m "not vcan" -q
host_rc=$?

echo "== vcan tests over SocketCAN vcan0 (two-process bench, UDS)"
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
vcan_rc=0
if [ -e /sys/class/net/vcan0 ]; then
    run_pytest "$PY" -m pytest -m vcan -q -rs tests/test_bench_e2e.py tests/test_uds_vcan.py
    vcan_rc=$?
elif [ -f "$VM" ]; then
    bash "$VM" --setup-only || { echo "test.sh: vcan-vm setup failed" >&2; vcan_rc=1; }
    if [ "$vcan_rc" -eq 0 ]; then
        run_pytest bash "$VM" --rw . --timeout 2700 -- "$PY" -m pytest -m vcan -q -rs tests/test_bench_e2e.py tests/test_uds_vcan.py
        vcan_rc=$?
    fi
else
    echo "test.sh: SKIPPED the vcan end-to-end test: no vcan0 on this host and no vcan-vm at $VM" >&2
fi

echo "== summary: host tests rc=$host_rc, vcan end-to-end rc=$vcan_rc"
[ "$host_rc" -eq 0 ] && [ "$vcan_rc" -eq 0 ]

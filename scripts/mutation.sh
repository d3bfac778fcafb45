#!/usr/bin/env bash
# Mutation testing (mutmut 3) of the safety code (issue 11 sec 6). Each module is mutated in its
# own mutmut run against a focused test selection (the unit tests that exercise that module; the
# whole suite would take hours per module on 2 cores). Not part of the default test run
# (scripts/test.sh): it takes long (wall time printed per module; see docs/faults.md).
#
#   bash scripts/mutation.sh                                       # the default modules
#   bash scripts/mutation.sh firmware_py/actuator_plausibility.py  # a subset
#   MUTATION_JOBS=2 MUTATION_KEEP=1 bash scripts/mutation.sh       # keep /tmp work dirs
#
# Works on a copy of the tracked files in a temporary directory (mutmut writes mutants/ and its
# configuration there, never into the work tree). Prints per module the surviving mutants with
# their diffs, the score killed / (killed + survived) and the wall time; at the end one line per
# module. docs/faults.md explains the survivors judged equivalent.
# Exit 0 when every module ran (survivors do not fail the script: they are reviewed by hand),
# 2 on bad input, 1 if mutmut itself failed.
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
# a git worktree has no .venv of its own: VENV=/work/main/.venv (or any venv with mutmut)
VENV=${VENV:-$ROOT/.venv}
[ -x "$VENV/bin/mutmut" ] || { echo "mutation.sh: no mutmut in $VENV (set VENV=...)" >&2; exit 2; }
PY=$VENV/bin/python
MUTMUT=$VENV/bin/mutmut
JOBS=${MUTATION_JOBS:-2}

# module -> the unit tests that exercise it (mutmut then runs, per mutant, only those of them
# that execute the mutated function)
tests_for() {
    case "$1" in
        firmware_py/phases.py) echo "tests/test_phases.py tests/test_phases_mutants.py tests/test_recovery_edge.py" ;;
        firmware_py/fault_monitor.py) echo "tests/test_fault_monitor.py tests/test_fault_monitor_mutants.py tests/test_force_noise_priming.py" ;;
        firmware_py/actuator_plausibility.py) echo "tests/test_actuator_plausibility.py tests/test_actuator_slow_detection.py tests/test_actuator_plausibility_mutants.py" ;;
        brdct_common/e2e_state_machine.py) echo "tests/test_e2e_state_machine.py tests/test_e2e_state_machine_mutants.py" ;;
        brdct_common/rx_monitor.py) echo "tests/test_rx_monitor.py tests/test_e2e_state_machine.py tests/test_rx_monitor_mutants.py" ;;
        brdct_common/e2e.py) echo "tests/test_e2e.py tests/test_codec_rx_paths.py tests/test_codec.py tests/test_e2e_mutants.py" ;;
        *) return 1 ;;
    esac
}
if [ "$#" -gt 0 ]; then MODULES=("$@"); else
    MODULES=(firmware_py/actuator_plausibility.py firmware_py/fault_monitor.py
             firmware_py/phases.py brdct_common/e2e_state_machine.py
             brdct_common/rx_monitor.py brdct_common/e2e.py)
fi
for m in "${MODULES[@]}"; do
    [ -f "$m" ] || { echo "mutation.sh: no such module: $m" >&2; exit 2; }
    tests_for "$m" > /dev/null || { echo "mutation.sh: no test selection for $m" >&2; exit 2; }
done

SUMMARY=$(mktemp)
trap 'rm -f "$SUMMARY"' EXIT
status=0
for m in "${MODULES[@]}"; do
    TESTS=$(tests_for "$m")
    WORK=$(mktemp -d /tmp/brdct-mutation.XXXXXX)
    git ls-files -z | xargs -0 tar -cf - -- | tar -xf - -C "$WORK"
    # uncommitted edits of the module and its tests count too
    for f in "$m" $TESTS; do cp "$f" "$WORK/$f"; done
    {
        echo "[mutmut]"
        echo "source_paths = ${m%%/*}"
        echo "only_mutate = $m"
        echo "also_copy ="
        # everything else the tests import; never the mutated package (that would overwrite the
        # mutants with the original)
        for d in firmware_py brdct_common plant_sim tools params dbc docs README.md; do
            [ "$d" = "${m%%/*}" ] || echo "    $d"
        done
        echo "pytest_add_cli_args_test_selection ="
        for t in $TESTS; do echo "    $t"; done
        # allocation tests (tracemalloc block counts) fail under mutmut's trampoline, which
        # allocates on every call of a mutated function: deselected, they judge the original only
        echo "pytest_add_cli_args ="
        for a in -p no:cacheprovider -q -x -k "not allocation_free"; do echo "    $a"; done
    } > "$WORK/setup.cfg"
    echo "=== mutation.sh: $m against $TESTS (work dir $WORK)"
    start=$(date +%s)
    # the mutants must shadow the editable install of the work tree; the directory must exist
    # before Python starts, or the import system caches "no such path" for it and the tests
    # silently import the unmutated work tree (mutmut then finds no test for any mutant)
    mkdir -p "$WORK/mutants"
    (cd "$WORK" && PYTHONPATH="$WORK/mutants" "$MUTMUT" run --max-children "$JOBS" > "$WORK/run.log" 2>&1)
    rc=$?
    end=$(date +%s)
    tr "\r" "\n" < "$WORK/run.log" | grep -v "^ *$" | tail -n 5
    (cd "$WORK" && PYTHONPATH="$WORK/mutants" "$MUTMUT" results --all true > "$WORK/results.txt" 2>&1)
    grep -E ": (survived|no tests|timeout|suspicious)" "$WORK/results.txt" | while read -r line; do
        name=${line%%:*}
        echo "--- $line"
        (cd "$WORK" && PYTHONPATH="$WORK/mutants" "$MUTMUT" show "$name" 2>/dev/null | sed -n '1,30p')
    done
    "$PY" - "$WORK/results.txt" "$((end - start))" "$rc" "$m" "$TESTS" <<'PY' | tee -a "$SUMMARY"
import collections, sys
counts = collections.Counter()
for line in open(sys.argv[1]):
    if ":" in line:
        counts[line.rsplit(":", 1)[1].strip()] += 1
killed, survived = counts.get("killed", 0), counts.get("survived", 0)
total = sum(counts.values())
score = 100.0 * killed / max(1, killed + survived)
detail = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
print(f"mutation.sh: {sys.argv[4]}: {total} mutants ({detail}); score {score:.1f} %; "
      f"{int(sys.argv[2])} s; tests {sys.argv[5]}; mutmut rc {sys.argv[3]}")
PY
    [ "$rc" -eq 0 ] || status=1
    [ -n "${MUTATION_KEEP:-}" ] || rm -rf "$WORK"
done
echo
echo "mutation.sh: final scores"
cat "$SUMMARY"
exit $status

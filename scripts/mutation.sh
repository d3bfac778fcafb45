#!/usr/bin/env bash
# Mutation testing (mutmut) of the safety code (issue 11 sec 6): firmware_py/phases.py,
# firmware_py/fault_monitor.py and firmware_py/actuator_plausibility.py against their unit tests.
# Not part of the default test run (scripts/test.sh): it takes long (timed and printed below).
#
#   bash scripts/mutation.sh                          # all three modules
#   bash scripts/mutation.sh firmware_py/actuator_plausibility.py   # a subset
#   MUTATION_JOBS=2 bash scripts/mutation.sh
#
# Works on a copy of the tracked files in a temporary directory (mutmut writes mutants/ and its
# configuration there, never into the work tree). Prints mutmut's per-mutant results, the
# surviving mutants with their diffs, the score killed / (killed + survived) and the wall time.
# docs/faults.md lists the survivors judged equivalent.
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=$ROOT/.venv/bin/python
MUTMUT=$ROOT/.venv/bin/mutmut
JOBS=${MUTATION_JOBS:-2}
if [ "$#" -gt 0 ]; then MODULES=("$@"); else
    MODULES=(firmware_py/phases.py firmware_py/fault_monitor.py firmware_py/actuator_plausibility.py)
fi
for m in "${MODULES[@]}"; do
    [ -f "$m" ] || { echo "mutation.sh: no such module: $m" >&2; exit 2; }
done
TESTS="tests/test_phases.py tests/test_fault_monitor.py tests/test_actuator_plausibility.py"
WORK=$(mktemp -d /tmp/brdct-mutation.XXXXXX)
[ -n "${MUTATION_KEEP:-}" ] || trap 'rm -rf "$WORK"' EXIT
git ls-files -z | (cd "$ROOT" && xargs -0 tar -cf - --) | tar -xf - -C "$WORK"
# uncommitted edits of the modules and tests count too
for f in "${MODULES[@]}" $TESTS; do cp "$f" "$WORK/$f"; done
{
    echo "[mutmut]"
    echo "source_paths = firmware_py"
    echo "only_mutate ="
    for m in "${MODULES[@]}"; do echo "    $m"; done
    echo "also_copy ="
    for d in brdct_common plant_sim tools params dbc docs README.md; do echo "    $d"; done
    echo "pytest_add_cli_args_test_selection ="
    for t in $TESTS; do echo "    $t"; done
    echo "pytest_add_cli_args = -p no:cacheprovider -q -x"
} > "$WORK/setup.cfg"
cd "$WORK"
start=$(date +%s)
# the mutants must shadow the editable install of the work tree
PYTHONPATH="$WORK/mutants" "$MUTMUT" run --max-children "$JOBS" > "$WORK/run.log" 2>&1
rc=$?
end=$(date +%s)
tr "\r" "\n" < "$WORK/run.log" | grep -v "^ *$" | tail -n 15
PYTHONPATH="$WORK/mutants" "$MUTMUT" results --all true > "$WORK/results.txt" 2>&1
grep -E ": (survived|no tests|timeout|suspicious)" "$WORK/results.txt" | while read -r line; do
    name=${line%%:*}
    echo "=== $line"
    PYTHONPATH="$WORK/mutants" "$MUTMUT" show "$name" 2>/dev/null | sed -n '1,30p'
done
"$PY" - "$WORK/results.txt" "$((end - start))" "$rc" "${MODULES[@]}" <<'PY'
import collections, sys
counts = collections.Counter()
for line in open(sys.argv[1]):
    if ":" in line:
        counts[line.rsplit(":", 1)[1].strip()] += 1
killed, survived = counts.get("killed", 0), counts.get("survived", 0)
total = sum(counts.values())
score = 100.0 * killed / max(1, killed + survived)
print(f"\nmutation.sh: modules {' '.join(sys.argv[4:])}")
print(f"mutation.sh: {total} mutants: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
print(f"mutation.sh: score killed/(killed+survived) = {score:.1f} %, wall time {int(sys.argv[2])} s (mutmut rc {sys.argv[3]})")
PY

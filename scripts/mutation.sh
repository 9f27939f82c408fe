#!/usr/bin/env bash
# Mutation testing with mutmut 3 (issue 25, part 5; not in CI: hours on two cores). One run per
# module, each restricted to the tests that exercise it:
#
#   bash scripts/mutation.sh                        # every module, one after the other
#   bash scripts/mutation.sh rewards geometry       # some of them
#   bash scripts/mutation.sh --resume solver        # go on with a stopped run (keeps results)
#   bash scripts/mutation.sh --retest shaping       # new tests: rerun the survivors against them
#   bash scripts/mutation.sh --summary              # the last scores, without running
#
# Modules: shaping (shaping/), rewards (crowdnav_pz/rewards.py), geometry
# (crowdnav_pz/geometry.py), transition (crowdnav_pz/transition.py), solver (the ORCA kernels,
# agents/policies/orca/solver.py).
#
# mutmut imports the mutated code from a folder of its own, by file path; this repository's
# folders install beneath crowdnav_pz (pyproject's package-dir), so each run first lays the
# package out as it is installed, in .mutation/<module>/crowdnav_pz (with the built ORCA loop),
# beside a copy of tests/ and a pyproject.toml holding the run's [tool.mutmut] settings. mutmut
# then works in .mutation/<module>/mutants; `cd .mutation/<module> && mutmut browse` (or
# `mutmut show NAME`) reads a run's mutants afterwards. The log of a run is
# .mutation/<module>.log.
#
# The score: killed / (mutants run - equivalent), where the equivalent mutants (a change no test can
# see: a fast path with the same result, a cache, an `out=` buffer) are listed with the reason
# in scripts/mutation_equivalent.txt; timeouts count as killed (the mutant hangs the tests),
# as mutmut counts them, and so do crashes. Needs the development venv (.venv, or VENV=...): the dev
# extra holds mutmut (pip install -e ".[dev]" -c constraints-dev.txt, as README says).
# The last scores are in docs/robustness.md ("Mutation testing").
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV=${VENV:-$ROOT/.venv}
MAX_CHILDREN=${MAX_CHILDREN:-2}
ALL_MODULES=(shaping rewards geometry transition solver)
RESUME=0
RETEST=0
SUMMARY_ONLY=0
MODULES=()
while [ $# -gt 0 ]; do
    case "$1" in
        --resume) RESUME=1; shift ;;
        --retest) RESUME=1; RETEST=1; shift ;;
        --summary) SUMMARY_ONLY=1; shift ;;
        shaping|rewards|geometry|transition|solver) MODULES+=("$1"); shift ;;
        *) echo "unknown argument: $1 (accepted: --resume, --retest, --summary, ${ALL_MODULES[*]})" >&2; exit 2 ;;
    esac
done
[ ${#MODULES[@]} -gt 0 ] || MODULES=("${ALL_MODULES[@]}")
PYTHON=$VENV/bin/python
MUTMUT=$VENV/bin/mutmut
[ -x "$MUTMUT" ] || { echo "mutmut is not installed in $VENV (pip install mutmut==3.8.1)" >&2; exit 2; }

# The files each module's mutants live in (globs relative to the staged package) and the tests
# that run against them.
mutated() {
    case "$1" in
        shaping) echo '"crowdnav_pz/shaping/*.py"' ;;
        rewards) echo '"crowdnav_pz/rewards.py"' ;;
        geometry) echo '"crowdnav_pz/geometry.py"' ;;
        transition) echo '"crowdnav_pz/transition.py"' ;;
        solver) echo '"crowdnav_pz/agents/policies/orca/solver.py"' ;;
    esac
}
tests() {
    case "$1" in
        shaping)
            local hardening=tests/shaping/test_hardening_shaping.py::test_
            echo '"tests/shaping/test_shaping.py",' \
                "\"${hardening}dta_values_stay_finite_and_within_the_bounds_the_rewards_imply\"," \
                "\"${hardening}shapers_on_env_episodes_give_finite_bounded_shaping\"," \
                "\"${hardening}shaper_step_refuses_bad_arguments_without_changing_its_state\"," \
                "\"${hardening}nrs_and_dta_constructors_refuse_non_series\"" ;;
        rewards|geometry|transition)
            echo '"tests/env/test_mechanics.py", "tests/env/test_env_behaviour.py",' \
                '"tests/env/test_env_api.py", "tests/env/test_bad_input.py",' \
                '"tests/env/test_vector.py", "tests/agents/test_cadrl.py"' ;;
        solver) echo '"tests/agents/test_orca.py", "tests/agents/test_orca_compiled.py"' ;;
    esac
}

stage() {
    local module=$1 dir=$ROOT/.mutation/$1
    rm -rf "$dir"
    mkdir -p "$dir/crowdnav_pz"
    # pyproject's package-dir: crowdnav_pz/ is the package, the other folders its subpackages
    cp -p crowdnav_pz/*.py "$dir/crowdnav_pz/"
    local sub
    for sub in agents shaping viz cli benchmarks files experiment integrations; do
        cp -rp "$sub" "$dir/crowdnav_pz/$sub"
    done
    cp -rp tests "$dir/tests"
    find "$dir" -name __pycache__ -prune -exec rm -rf {} +
    ls "$dir"/crowdnav_pz/agents/policies/orca/_compiled*.so >/dev/null 2>&1 \
        || echo "note: the compiled ORCA loop is not built; ORCA runs on numpy alone" >&2
    cat > "$dir/pyproject.toml" <<EOF
# Written by scripts/mutation.sh for the mutation run of '$module'.
[tool.pytest.ini_options]
testpaths = ["tests"]
addopts = "-q -p no:cacheprovider"
markers = ["slow: builds, subprocesses, Ray or the ecosystem learners"]
faulthandler_timeout = 600

[tool.mutmut]
source_paths = ["crowdnav_pz"]
only_mutate = [$(mutated "$module")]
pytest_add_cli_args_test_selection = [$(tests "$module")]
pytest_add_cli_args = ["-p", "no:cacheprovider"]
EOF
}

run() {
    local module=$1 dir=$ROOT/.mutation/$1 log=$ROOT/.mutation/$1.log
    local names=()
    if [ "$RESUME" = 0 ] || [ ! -d "$dir/mutants" ]; then
        stage "$module"
    elif [ "$RETEST" = 1 ]; then
        # the tests as they are now (mutmut copies them on into mutants/ and collects the
        # coverage of the new ones), and the mutants no test killed before, by name
        rm -rf "$dir/tests" && cp -rp tests "$dir/tests"
        find "$dir/tests" -name __pycache__ -prune -exec rm -rf {} +
        mapfile -t names < <(cd "$dir" && "$MUTMUT" results 2>/dev/null \
            | sed -n 's/^ *\([^ ]*\): \(survived\|no tests\|timeout\|suspicious\)$/\1/p')
        if [ ${#names[@]} = 0 ]; then
            echo "mutation run of $module: no mutant left alive"
            return
        fi
    fi
    echo "mutation run of $module (${#names[@]} named mutants, 0 = all): log $log"
    # mutmut redraws a spinner and its progress with carriage returns: the log keeps every
    # 50th progress line and everything else
    (cd "$dir" && OMP_NUM_THREADS=1 "$MUTMUT" run --max-children "$MAX_CHILDREN" "${names[@]}") \
        2>&1 | tr '\r' '\n' | grep --line-buffered -v '^[^ ]* Running \|^$' \
        | awk 'NR % 50 == 0 || !/mutations\/second/' > "$log" || true
    (cd "$dir" && "$MUTMUT" export-cicd-stats >/dev/null)
}

summary() {
    "$PYTHON" - "$ROOT" "$@" <<'EOF'
"""Per module: killed / survived / equivalent / timeout / no tests, and the score."""
import json
import subprocess
import sys
from pathlib import Path

root = Path(sys.argv[1])
equivalent: set[str] = set()
for line in (root / "scripts/mutation_equivalent.txt").read_text().splitlines():
    if line.strip() and not line.startswith("#"):
        equivalent.add(line.split()[0])
print(f"{'module':<11} {'mutants':>7} {'run':>5} {'killed':>6} {'survived':>8} {'equiv.':>6} "
      f"{'timeout':>7} {'no tests':>8} {'score':>7}")
for module in sys.argv[2:]:
    folder = root / ".mutation" / module
    stats = folder / "mutants" / "mutmut-cicd-stats.json"
    if not stats.exists():
        print(f"{module:<11} (no run)")
        continue
    counts = json.loads(stats.read_text())
    listing = subprocess.run(
        [str(Path(sys.executable).parent / "mutmut"), "results", "--all", "true"],
        cwd=folder, capture_output=True, text=True, check=True,
    ).stdout
    status = dict(line.strip().rsplit(": ", 1) for line in listing.splitlines() if ": " in line)
    survived = [name for name, state in status.items() if state == "survived"]
    no_tests = [name for name, state in status.items() if state == "no tests"]
    equal = [name for name in survived + no_tests if name in equivalent]
    alive = len(survived) + len(no_tests) - len(equal)
    killed = counts["killed"] + counts["timeout"] + counts["segfault"] + counts["suspicious"]
    total = counts["total"] - counts.get("skipped", 0)
    run = killed + len(survived) + len(no_tests)  # the rest was not run (a stopped run)
    counted = run - len(equal)
    score = 100.0 * killed / counted if counted else 100.0
    print(f"{module:<11} {total:>7} {run:>5} {counts['killed']:>6} {len(survived):>8} "
          f"{len(equal):>6} {counts['timeout']:>7} {len(no_tests):>8} {score:>6.1f}%")
    for name in survived + no_tests:
        if name not in equivalent:
            print(f"    alive: {name}")
    if alive == 0:
        print("    every non-equivalent mutant killed")
    if run < total:
        print(f"    partial: {total - run} of {total} mutants not run")
EOF
}

if [ "$SUMMARY_ONLY" = 0 ]; then
    for module in "${MODULES[@]}"; do
        run "$module"
    done
fi
summary "${MODULES[@]}"

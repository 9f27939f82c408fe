#!/usr/bin/env bash
# The compiled ORCA loop under AddressSanitizer and UndefinedBehaviorSanitizer (not the default
# build, not in CI): builds agents/policies/orca/_compiled.c with -fsanitize=address,undefined into a
# temporary folder, then runs scripts/sanitize_orca_fuzz.py (hypothesis: the compiled loop
# against the numpy kernels, and hostile direct calls) with that build loaded and libasan
# preloaded into Python, and optionally the ORCA test files with the same build.
#
#   bash scripts/sanitize_orca.sh                  # 2000 examples per check, seed 0
#   bash scripts/sanitize_orca.sh --examples 20000 --seed 7
#   bash scripts/sanitize_orca.sh --with-tests     # also tests/agents/test_orca*.py
#
# Needs gcc (with libasan and libubsan) and the development venv (.venv, or VENV=...).
# Any sanitizer finding aborts the run with its report and a non-zero status; the last line
# is the fuzz's JSON summary. The last result is in docs/robustness.md.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
EXAMPLES=2000
SEED=0
WITH_TESTS=0
while [ $# -gt 0 ]; do
    case "$1" in
        --examples) EXAMPLES=$2; shift 2 ;;
        --seed) SEED=$2; shift 2 ;;
        --with-tests) WITH_TESTS=1; shift ;;
        *) echo "unknown argument: $1 (accepted: --examples N, --seed S, --with-tests)" >&2; exit 2 ;;
    esac
done
PYTHON=${VENV:-$ROOT/.venv}/bin/python
CC=${CC:-gcc}
BUILD=$(mktemp -d "${TMPDIR:-/tmp}/crowdnav-pz-asan.XXXXXX")
trap 'rm -rf "$BUILD"' EXIT

INCLUDE=$("$PYTHON" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
SUFFIX=$("$PYTHON" -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
MODULE=$BUILD/_compiled$SUFFIX
# setup.py's flags (-O2 -ffp-contract=off -fno-fast-math, so the very same float operations)
# plus the sanitizers (float-cast-overflow is not in gcc's "undefined": it catches a double cast
# to an integer or float that cannot hold it); every finding is fatal (-fno-sanitize-recover).
"$CC" -shared -fPIC -O2 -g -ffp-contract=off -fno-fast-math -fno-omit-frame-pointer \
    -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all -Wall -Wextra \
    -I"$INCLUDE" agents/policies/orca/_compiled.c -o "$MODULE" -lm
echo "built $MODULE with -fsanitize=address,undefined,float-cast-overflow ($("$CC" --version | head -1))"

LIBASAN=$("$CC" -print-file-name=libasan.so)
LIBUBSAN=$("$CC" -print-file-name=libubsan.so)
# Python itself is not instrumented: its allocations are never freed at exit (leak checks
# off); the first finding aborts with a stack.
export LD_PRELOAD="$LIBASAN $LIBUBSAN"
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:halt_on_error=1:detect_stack_use_after_return=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export PYTHONFAULTHANDLER=1

status=0
"$PYTHON" scripts/sanitize_orca_fuzz.py --module "$MODULE" --examples "$EXAMPLES" --seed "$SEED" \
    || status=$?
if [ "$WITH_TESTS" = 1 ] && [ "$status" = 0 ]; then
    CROWDNAV_PZ_COMPILED_ORCA=$MODULE "$PYTHON" -m pytest -p no:cacheprovider \
        -p scripts.sanitize_orca_plugin tests/agents/test_orca_compiled.py \
        tests/agents/test_orca.py || status=$?
fi
if [ "$status" = 0 ]; then
    echo "sanitizers: no finding"
else
    echo "sanitizers: FAILED (status $status)" >&2
fi
exit "$status"

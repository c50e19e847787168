#!/usr/bin/env bash
# Run the whole test suite (bootstraps .venv/ first). Extra arguments go to pytest.
#
# Two phases (tests/conftest.py says why): every test not marked `realtime` on
# $AAUBOT_TEST_WORKERS pytest-xdist workers (default: one per core), whole files to a
# worker; then the `realtime` tests (wall-clock deadlines across processes) one at a time
# with nothing else running.  Tests marked `throughput` (a real-time throughput this 2-core
# machine does not meet reliably) are left out.  The exit status is the first phase's failure, else the
# second's; "no test selected" (pytest's 5, e.g. a path with no realtime test) is no failure.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bootstrap.sh
source "$root/scripts/bootstrap.sh"
cd "$root"
ruff check src tests benchmarks
# Bytecode caches on: pytest's rewritten test modules and the compiled sources are reused
# by the second phase and by every server process the platform tests start (an
# environment with PYTHONDONTWRITEBYTECODE set re-rewrote them: ~5 s per collection here).
unset PYTHONDONTWRITEBYTECODE
# Unless an argument names what to run (anything not starting with "-", e.g. a path or a
# -k expression), each phase collects only its own files: the second phase exactly
# tests/realtime_files.txt, the first everything else.
phase1=() phase2=()
selects=0
for a in "$@"; do case "$a" in -*) ;; *) selects=1 ;; esac; done
if [ "$selects" = 0 ]; then
    while read -r f; do
        case "$f" in ''|'#'*) continue ;; esac
        phase1+=("--ignore=tests/$f")
        phase2+=("tests/$f")
    done < tests/realtime_files.txt
fi
start=$(date +%s)
rc1=0
python -m pytest -n "${AAUBOT_TEST_WORKERS:-auto}" --dist loadfile -m "not realtime and not throughput" ${phase1[@]+"${phase1[@]}"} "$@" || rc1=$?
rc2=0
python -m pytest -p no:xdist -m "realtime and not throughput" ${phase2[@]+"${phase2[@]}"} "$@" || rc2=$?
echo "[test.sh] both phases: $(( $(date +%s) - start )) s (parallel phase rc $rc1, realtime phase rc $rc2)" >&2
[ "$rc1" = 5 ] && rc1=0
[ "$rc2" = 5 ] && rc2=0
[ "$rc1" != 0 ] && exit "$rc1"
exit "$rc2"

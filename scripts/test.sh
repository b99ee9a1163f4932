#!/usr/bin/env bash
# The whole test suite, as `make test` runs it, in two phases:
#   1. every test that does not race the wall clock, on every core (pytest-xdist, one process per
#      core, the tests of one file kept together so that its module fixtures are built once, the
#      longest files first: tests/conftest.py's LONGEST_FIRST);
#   2. the tests marked `alone` (tests/conftest.py says which: live nodes, players, browsers and
#      servers judged against the wall clock), one at a time on an otherwise idle machine.
# Both phases always run, each ending with its 15 slowest tests (the suite's budget is 15 min);
# the exit status is the first phase's failure, else the second's.
# Extra arguments go to both phases (e.g. `scripts/test.sh tests/test_replay.py -x`);
# VIVRIDE_TEST_WORKERS sets phase 1's process count (default: the number of cores).
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PY=.venv/bin/python
# Every core (GNU nproc would follow OMP_NUM_THREADS: a shell that sets it to 1 for numpy still
# has every core for the test processes)
workers="${VIVRIDE_TEST_WORKERS:-$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc 2>/dev/null || echo 2)}"
# --no-loadscope-reorder keeps the collection order (the longest files first); pytest-xdist's
# default order, the files with the most tests first, started the 3-test clean-clone file
# (3.5 min) 69th of 74 and the colcon build 72nd.
phase1=(-m "not alone" -n "$workers" --dist loadfile --no-loadscope-reorder --durations=15)
phase2=(-m alone -p no:xdist --durations=15)

status() {  # pytest's "no tests collected" (5) is not a failure when a phase has nothing to run
  [ "$1" -eq 5 ] && echo 0 || echo "$1"
}
echo "== phase 1: tests that do not race the wall clock, $workers processes" >&2
"$PY" -m pytest "${phase1[@]}" "$@"
first=$(status $?)
echo "== phase 2: tests that run against the wall clock, one at a time" >&2
"$PY" -m pytest "${phase2[@]}" "$@"
second=$(status $?)
[ "$first" -ne 0 ] && exit "$first"
exit "$second"

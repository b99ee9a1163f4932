#!/usr/bin/env bash
# The whole test suite, as `make test` runs it, in two phases:
#   1. every test that does not race the wall clock, on every core (pytest-xdist, one process per
#      core, the tests of one file kept together so that its module fixtures are built once);
#   2. the tests marked `alone` (tests/conftest.py says which: live nodes, players, browsers and
#      servers judged against the wall clock), one at a time on an otherwise idle machine.
# Both phases always run, each ending with its 15 slowest tests (the suite's budget is 15 min);
# the exit status is the first phase's failure, else the second's.
# Extra arguments go to both phases (e.g. `scripts/test.sh tests/test_replay.py -x`);
# VIVRIDE_TEST_WORKERS sets phase 1's process count (default: the number of cores).
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PY=.venv/bin/python
workers="${VIVRIDE_TEST_WORKERS:-$(nproc 2>/dev/null || echo 2)}"

status() {  # pytest's "no tests collected" (5) is not a failure when a phase has nothing to run
  [ "$1" -eq 5 ] && echo 0 || echo "$1"
}
echo "== phase 1: tests that do not race the wall clock, $workers processes" >&2
"$PY" -m pytest -m "not alone" -n "$workers" --dist loadfile --durations=15 "$@"
first=$(status $?)
echo "== phase 2: tests that run against the wall clock, one at a time" >&2
"$PY" -m pytest -m alone -p no:xdist --durations=15 "$@"
second=$(status $?)
[ "$first" -ne 0 ] && exit "$first"
exit "$second"

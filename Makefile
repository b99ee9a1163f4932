# The two commands of README.md:
#   make demo   set up (first run: a few minutes) and run the main job
#   make test   set up and run the whole test suite
.PHONY: setup demo test bench

setup:
	@bash scripts/setup.sh

demo: setup
	@.venv/bin/vivride demo

test: setup
	@bash scripts/test.sh

bench: setup
	@for b in bench/bench_*.py; do echo "== $$b"; .venv/bin/python $$b || exit 1; done

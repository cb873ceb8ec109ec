# `make run` and `make test` are the two commands of the README: each sets up .venv on first use.
# `make run` is the main job: seed 001's DLO-in-hole recipe, 3 trials on the simulated cell.
export MUJOCO_GL ?= egl
VENV := .venv/bin

.PHONY: setup run test bench

setup:
	@bash scripts/setup.sh

run: setup
	$(VENV)/cell run recipes/insert_wire.yaml --trials 3

test: setup
	$(VENV)/python -m pytest -q

bench: setup
	@for b in bench/bench_*.py; do echo "== $$b"; $(VENV)/python $$b || exit 1; done

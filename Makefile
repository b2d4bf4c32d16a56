# Two commands on a fresh machine: `make run` (a whole SITL mission) and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,cluster]'
	# The first run compiles the numba kernels and caches them beside the sources: pay it
	# here rather than in the first mission or test. One in-process study run per controller
	# (radar obstacles, the berth) calls every kernel, with no ground station timing out
	# while a slow machine compiles.
	rm -f $(VENV)/compile-run.sqlite
	$(BIN)/otter-gcs montecarlo --missions missions/thesis.waypoints --runs 1 --workers 1 \
	  --obstacles-as radar --db $(VENV)/compile-run.sqlite > /dev/null
	# The sources' bytecode too: an editable install leaves it to the first import, which
	# does not write it where PYTHONDONTWRITEBYTECODE is set, and every start then compiles
	# the programs' modules from source again.
	$(BIN)/python -m compileall -q plant autopilot gcs
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/otter-sitl run missions/thesis.waypoints --scenario missions/thesis_case1.toml --controller stc --out out/thesis_case1

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports
	$(BIN)/pytest -q -n 4 --dist loadgroup

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_plant.py

clean:
	rm -rf $(VENV) out .pytest_cache

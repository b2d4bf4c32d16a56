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
	# here, once per controller, rather than in the first mission or test.
	for c in pid pidsmc stc; do \
	  $(BIN)/otter-sitl run missions/thesis.waypoints --scenario missions/thesis_case1.toml \
	    --plant internal --no-plots --controller $$c --out $(VENV)/compile-run/$$c > /dev/null \
	    || exit 1; \
	done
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

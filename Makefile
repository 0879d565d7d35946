# Two commands on a fresh machine:  `make run`  and  `make test`.
# Each creates the project venv (.venv) with the pinned torch on first use.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed

.PHONY: run test test-fast lint bench mutation clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/flowdet run stop_and_go --out runs/run_stop_and_go --overwrite
	@echo "report: runs/run_stop_and_go/report.html (open it in a browser)"
	@echo "flowdet on PATH in this shell: source $(VENV)/bin/activate"

test: lint
	$(BIN)/python -m pytest -q

test-fast: lint
	$(BIN)/python -m pytest -q -m "not slow"   # every package's quick tests, about a minute on 2 cores

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulator.py --out benchmarks/results
	$(BIN)/python benchmarks/bench_detectors.py --out benchmarks/results
	$(BIN)/python benchmarks/bench_flow.py --out benchmarks/results
	$(BIN)/python benchmarks/bench_selection.py --out benchmarks/results
	$(BIN)/python benchmarks/bench_latency_profile.py --out benchmarks/results
	$(BIN)/python benchmarks/bench_sweep.py --out benchmarks/results

mutation: $(STAMP)
	$(BIN)/python tests/mutation.py --out runs/mutation

clean:
	rm -rf $(VENV) runs

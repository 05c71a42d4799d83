# C2Dex — set-up, tests, demo, benchmarks, tables.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
C2DEX  := $(BIN)/c2dex

.PHONY: setup test test-all lint demo bench bench-engine bench-models bench-synth clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[ray,rl,dev]'
	touch $@

# the fast default set (slow tests are marked and deselected in pyproject.toml)
test: setup
	MUJOCO_GL=egl $(BIN)/python -m pytest -q; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi; exit $$rc

test-all: setup
	MUJOCO_GL=egl $(BIN)/python -m pytest -q -m ""

lint: setup
	$(BIN)/ruff check c2dex_flow tests benchmarks examples

# the engine on the toy pipeline (the C2Dex pipeline joins when its stages land)
demo: setup
	$(BIN)/python examples/toy/make_data.py examples/toy/data 20
	$(C2DEX) --help >/dev/null
	cd examples/toy && ../../$(C2DEX) run all -j 2
	cd examples/toy && ../../$(C2DEX) status
	@echo "toy results: examples/toy/results/toy/base/summary.csv"

bench: bench-engine bench-models bench-synth

bench-engine: setup
	$(BIN)/python benchmarks/bench_engine.py

clean:
	rm -rf cache results examples/toy/cache examples/toy/results examples/toy/data examples/toy/compute.log

bench-models: setup
	$(BIN)/python benchmarks/bench_models.py

bench-synth: setup
	$(BIN)/python benchmarks/bench_synth.py

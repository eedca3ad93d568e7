# vagn — the two commands: `make demo` and `make test`. Both set up .venv themselves.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DEMO   := runs/demo
# pytest-xdist: one worker per core, each test file on one worker (its module fixtures built once)
WORKERS ?= auto
PYTEST := $(BIN)/python -m pytest -q -n $(WORKERS) --dist loadfile

.PHONY: venv ros1 test test-fast lint bench demo clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

test: venv ros1  ## the whole suite, slow end-to-end tests included (what CI runs)
	$(PYTEST)

test-fast: venv ros1  ## skip the slow end-to-end tests
	$(PYTEST) -m "not slow"

ros1:  ## Debian's ROS1 and .venv/ros1 for the robot-node tests (root; quick when installed)
	bash scripts/install-ros1.sh

lint: venv
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/vermin -q --no-tips --violations -t=3.8- --eval-annotations src/vagn/runtime

bench: venv
	@for script in benchmarks/bench_*.py; do echo "== $$script"; $(BIN)/python $$script || exit 1; done

demo: venv  ## the whole pipeline on the built-in course into runs/demo/ (configs/pipeline.yaml)
	$(BIN)/vagn pipeline configs/pipeline.yaml
	@echo "demo: the report is $(DEMO)/report/tables.md (metrics.json, metrics.csv, plots);"
	@echo "      the robot bundle $(DEMO)/bundle/ (vagn bundle-check $(DEMO)/bundle)"

clean:
	rm -rf runs .pytest_cache .mypy_cache .ruff_cache

# vagn — the two commands: `make demo` and `make test`. Both set up .venv themselves.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DEMO   := runs/demo

.PHONY: venv test test-fast lint bench demo clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

test: venv  ## the whole suite, slow end-to-end tests included (what CI runs)
	$(BIN)/python -m pytest -q

test-fast: venv  ## skip the slow end-to-end tests
	$(BIN)/python -m pytest -q -m "not slow"

lint: venv
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/vermin -q --no-tips --violations -t=3.8- --eval-annotations src/vagn/runtime

bench: venv
	@for script in benchmarks/bench_*.py; do echo "== $$script"; $(BIN)/python $$script || exit 1; done

demo: venv  ## the pipeline on the built-in course (the stages land issue by issue)
	mkdir -p $(DEMO)
	test -e $(DEMO)/demo.bag || $(BIN)/vagn simulate --out $(DEMO)/demo.bag --seed 0 --plot
	$(BIN)/vagn info $(DEMO)/demo.bag
	$(BIN)/vagn ingest $(DEMO)/demo.bag --out $(DEMO)/demo --force
	$(BIN)/vagn info $(DEMO)/demo
	$(BIN)/vagn segment $(DEMO)/demo --manual $(DEMO)/segments.yaml
	$(BIN)/vagn tune $(DEMO)/demo --out $(DEMO)/library.yaml --workers 2 --seed 0
	@echo "demo: $(DEMO)/demo.bag (ground truth $(DEMO)/segments.yaml, picture $(DEMO)/demo.png),"
	@echo "      the demo $(DEMO)/demo/ and its segments, the library $(DEMO)/library.yaml"

clean:
	rm -rf runs .pytest_cache .mypy_cache .ruff_cache

# rattlejax: `make run` runs the demo on built-in defaults, `make test` the test suite.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench docs clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[test,cluster,dev]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/python -m rattlejax demo --out out

# the test files run in PYTEST_WORKERS processes (pytest-xdist; each file whole in one of them,
# so a file's shared fixtures and compiled programs serve all its tests); 1 runs in this one
PYTEST_WORKERS ?= 2

test: $(STAMP)
	$(BIN)/python -m pytest -q $(if $(filter 1,$(PYTEST_WORKERS)),,-n $(PYTEST_WORKERS) --dist loadfile)

# ruff (lint + format) and pyright over the package, tests, scripts and benchmarks
lint: $(STAMP)
	$(BIN)/ruff check rattlejax tests scripts benchmarks docs/hooks.py
	$(BIN)/ruff format --check rattlejax tests scripts benchmarks docs/hooks.py
	$(BIN)/pyright

# the numba anchor of the benchmarks needs the bench extra
BENCH_STAMP := $(VENV)/.installed-bench

$(BENCH_STAMP): $(STAMP)
	$(BIN)/pip install -q -e ".[test,bench]"
	touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	$(BIN)/python benchmarks/run.py

# the reference site (mkdocs-material + mkdocstrings + mkdocs-jupyter) -> build/site/
DOCS_STAMP := $(VENV)/.installed-docs

$(DOCS_STAMP): $(STAMP)
	$(BIN)/pip install -q -e ".[docs]"
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

clean:
	rm -rf $(VENV) out .pytest_cache

# Quick start: `make demo` (the main job on the embedded defaults) and `make test`.
# Both create .venv on first use and install the project with its dev extras into it.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/fpca demo

lint: $(STAMP)
	$(BIN)/ruff check fpca service clients tests bench
	$(BIN)/mypy fpca service clients

test: lint
	$(BIN)/pytest

bench: $(STAMP)
	$(BIN)/python bench/bench_kernels.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

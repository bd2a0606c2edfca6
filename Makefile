# Quick start: `make serve` (the main job: the service on the embedded defaults) and `make test`.
# `make demo` is the offline tour (analysis, held-out evaluation, BVH and NAO exports into out/demo/).
# Both create .venv on first use and install the project with its dev extras into it, pinned by requirements-dev.lock.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: serve demo test lint bench lock clean

$(STAMP): pyproject.toml requirements-dev.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c requirements-dev.lock -e '.[dev]'
	touch $(STAMP)

serve: $(STAMP)
	$(BIN)/fpca serve

demo: $(STAMP)
	$(BIN)/fpca demo

lint: $(STAMP)
	$(BIN)/ruff check fpca service clients tests bench
	$(BIN)/mypy fpca service clients

test: lint
	$(BIN)/pytest

bench: $(STAMP)
	$(BIN)/python bench/bench_kernels.py

# Regenerate requirements.lock / requirements-dev.lock after changing dependencies in pyproject.toml.
lock:
	PYTHON=$(PYTHON) tools/lock.sh

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

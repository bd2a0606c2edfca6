# Quick start: `make serve` (the main job: the service on the embedded defaults) and `make test`.
# `make docs` builds the documentation site (MkDocs, docs/ -> site/) with warnings as errors; `make test` runs it too.
# `make demo` is the offline tour (analysis, held-out evaluation, BVH and NAO exports into out/demo/).
# Both create .venv on first use and install the project with its dev extras into it, pinned by requirements-dev.lock.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: serve demo test lint docs bench lock clean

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
	$(BIN)/ruff check fpca service clients tests bench tools
	$(BIN)/mypy fpca service clients bench tools tests
	$(BIN)/lint-imports

# --strict: a broken link, a missing page in the nav or a docstring the API reference cannot read fails the build.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

test: lint docs
	$(BIN)/pytest

bench: $(STAMP)
	$(BIN)/python bench/bench_kernels.py

# Regenerate requirements.lock / requirements-dev.lock after changing dependencies in pyproject.toml.
lock:
	PYTHON=$(PYTHON) tools/lock.sh

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache site

# Mutation testing of the core (not CI): a seeded sample of cosmic-ray's mutants per module, each running its module's
# tests, in a scratch copy of the tree; prints the score per module and the survivors, writes docs/MUTATION.md.
# CPU heavy: one worker, niced; the committed sample (295 mutants, targets.toml) takes ~2 h on 2 cores, each module
# bounded by --max-minutes. `make mutation MUTATION_ARGS="--modules planning --sample 10"` for a part;
# `--keep-killed` reuses the last run's kills at unchanged lines; `--tree NAME` lets two runs go in parallel.
.PHONY: mutation
MUTATION_ARGS ?=
mutation: $(STAMP)
	nice -n 10 $(BIN)/python tools/mutation/run.py --report docs/MUTATION.md $(MUTATION_ARGS)

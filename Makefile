# exotune: `make run` starts the product with demo data, `make test` runs the tests.
# Both create the virtual environment and install what they need on first use.

PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed-$(shell cat pyproject.toml | sha256sum | cut -c1-12)
HOST   ?= 127.0.0.1
PORT   ?= 8000
PYTEST_ARGS ?=
# pytest-xdist workers: the tests are independent (their own databases, queues, ports, paths)
TEST_WORKERS ?= 2
# ESLint for frontend/js, pinned by tools/eslint/package-lock.json, installed there by `npm ci`
ESLINT_DIR    = tools/eslint
ESLINT_STAMP  = $(ESLINT_DIR)/node_modules/.installed-$(shell cat $(ESLINT_DIR)/package-lock.json | sha256sum | cut -c1-12)

.PHONY: run test lint bench venv clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch is pinned to the CPU build (pyproject.toml); pip takes it from local wheels when present
	$(BIN)/python -m pip install -q -e '.[dev]'
	@rm -f $(VENV)/.installed-*
	@touch $@

venv: $(STAMP)

# npm ci empties node_modules first, so an older stamp goes with it
$(ESLINT_STAMP): $(ESLINT_DIR)/package-lock.json
	@command -v npm >/dev/null || { echo "make lint needs node (>= 18.18) and npm for ESLint"; exit 1; }
	npm ci --prefix $(ESLINT_DIR) --ignore-scripts --no-audit --no-fund --loglevel=error
	@touch $@

run: $(STAMP)
	$(BIN)/exotune serve --demo --host $(HOST) --port $(PORT)

test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) $(PYTEST_ARGS)

lint: $(STAMP) $(ESLINT_STAMP)
	$(BIN)/ruff check backend models tests bench migrations
	$(BIN)/ruff format --check backend models tests bench migrations
	$(BIN)/mypy
	$(ESLINT_DIR)/node_modules/.bin/eslint --config $(ESLINT_DIR)/eslint.config.js frontend/js

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[dev,bench]'
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis

# Constraint Lab. Every target creates .venv when it is missing.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
BASE    := $(VENV)/.installed-base
STAMP   := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: run test test-postgres test-slow test-all fuzz fuzz-postgres bench lint format migrate clean-venv lcmtypes

# What `make run` needs: the app, its workers and the hardware connector's LCM; neither Ray nor
# PostgreSQL (optional extras, docs/SCALE.md).
$(BASE): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# The CPU build of torch (docs/pitfalls.md: a plain `torch` pulls a multi-GB CUDA build).
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[hardware]'
	touch $(BASE)

# The test environment adds the dev tools and the optional extras, so the PostgreSQL and Ray
# tests run on a fresh machine.
$(STAMP): $(BASE)
	$(BIN)/pip install --quiet -e '.[dev,hardware,postgres,ray]'
	touch $(STAMP)

## Start the app and one worker with embedded defaults (SQLite in ./var, 127.0.0.1:8000).
run: $(BASE)
	$(BIN)/python -m app serve --workers $${CLAB_WORKERS:-1}

migrate: $(BASE)
	$(BIN)/python -m app migrate

## The whole default suite (unit, integration, browser e2e); slow tests are `make test-slow`.
## The browser tests drive Chromium: tools/ensure_browser.sh finds or installs one, or names the
## command that does.
test: $(STAMP)
	@b=$$(tools/ensure_browser.sh $(BIN)/python) || exit 1; CLAB_CHROMIUM=$$b $(BIN)/python -m pytest $(PYTEST_ARGS)

## The DB-facing tests (marker `db`) against a throwaway PostgreSQL server (tests/pg.py).
test-postgres: $(STAMP)
	$(BIN)/python -m tests.pg run -- $(BIN)/python -m pytest -m 'db and not sqlite and not slow' $(PYTEST_ARGS)

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow $(PYTEST_ARGS)

test-all: $(STAMP)
	@b=$$(tools/ensure_browser.sh $(BIN)/python) || exit 1; CLAB_CHROMIUM=$$b $(BIN)/python -m pytest -m '' $(PYTEST_ARGS)

## Schemathesis, every check, against `app serve` on a seeded temporary DB; fails on any 5xx or
## schema violation. FUZZ_SECONDS (default 300) bounds it; FUZZ_SEED replays a run.
fuzz: $(STAMP)
	$(BIN)/python -m tests.app.fuzz

## The same fuzz with the app on a fresh database of a throwaway PostgreSQL server (tests/pg.py).
fuzz-postgres: $(STAMP)
	$(BIN)/python -m tests.pg run -- $(BIN)/python -m tests.app.fuzz

## Benchmarks: print figures and ratios against baselines measured in the same run.
bench: $(STAMP)
	@set -e; for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b; done

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

## Regenerate Drake's LCM types (worker/hardware/lcmtypes/drake) with lcm-gen.
lcmtypes: $(STAMP)
	$(BIN)/python -m worker.hardware.lcmtypes.generate

clean-venv:
	rm -rf $(VENV)

# One-command set-up: each target creates .venv when missing, installs, and runs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast lint bench clean firmware-test

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml setup.py
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pepperjax tables rig=thesis

test: $(STAMP) firmware-test
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n 2 --dist loadfile -q --durations=25

# the edit loop: everything but the tests marked slow (end-to-end runs of the apps)
test-fast: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n 2 --dist loadfile -q -m "not slow"

firmware-test:
	$(MAKE) -C hardware/firmware test

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python experiments/benchmark_cpd.py

clean:
	rm -rf $(VENV) outputs multirun .pytest_cache

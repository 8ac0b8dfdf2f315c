# `make test` and `make run` set everything up on a fresh machine: they create .venv when it is
# missing and install the project (with its dev extra) into it, then do their job.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test run lint typecheck bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[dev]'
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check planner service tests bench
	$(BIN)/ruff format --check planner service tests bench

typecheck: $(STAMP)
	$(BIN)/mypy

test: lint typecheck
	$(BIN)/pytest -q

run: $(STAMP)
	$(BIN)/grasp-planner serve --host 127.0.0.1 --port 8000

bench: $(STAMP)
	$(BIN)/python bench/table1.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

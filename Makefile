# `make test` and `make run` set everything up on a fresh machine: they create .venv when it is
# missing and install the project (with its dev extra) into it, then do their job.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test run lint typecheck browser bench clean container-test docs docs-serve

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[dev]'
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check planner service tests bench docs/plots.py
	$(BIN)/ruff format --check planner service tests bench docs/plots.py

typecheck: $(STAMP)
	$(BIN)/mypy

# The browser tests drive Debian's Chromium (Playwright cannot download its own browser here).
# As root this installs it when missing; otherwise it says what to install.
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	  else echo "the browser tests need Chromium: sudo apt-get install chromium" >&2; exit 1; fi; }

# pytest-xdist: one process per core (at most 4: each starts pools, servers and browsers)
test: lint typecheck browser
	$(BIN)/pytest -q -n auto --maxprocesses 4 --dist loadgroup

run: $(STAMP)
	$(BIN)/grasp-planner serve --host 127.0.0.1 --port 8000

# The lab container, built and run for real with podman (docker/README.md). As root: apt-get
# installs podman and what it needs where missing and sets up containers.conf
# (docker/podman-host.sh), pulls the base image or makes a stand-in where no registry answers
# (docker/base-image.sh), then builds the image and checks a hardened container of it
# (docker/smoke.sh). $(STAMP): the smoke test compares the container's plan with this venv's CLI.
container-test: $(STAMP)
	bash docker/podman-host.sh
	bash docker/base-image.sh
	bash docker/smoke.sh

# The documentation site (mkdocs.yml): the figures from docs/data/*.json (docs/plots.py, a hook
# of the build), then the pages, strictly (a broken link, anchor or API reference fails), into
# site/. `make test` builds it too (tests/docs_site/test_site.py), and opens it in a browser.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

docs-serve: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve --strict --dev-addr 127.0.0.1:8001

bench: $(STAMP)
	$(BIN)/python bench/table1.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache site docs/img

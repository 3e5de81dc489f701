# The two commands of the README (`make demo`, `make test`) build their own virtual environment
# from nothing: torch is installed first as the CPU build (torch==2.13.0) so that nothing pulls a
# multi-GB CUDA build, then the package with its extras.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.msviper-installed

.PHONY: demo test lint docs docs-check bench clean-venv

PLUGIN_SOURCES := $(wildcard plugins/*/pyproject.toml plugins/*/*/*.py)

$(STAMP): pyproject.toml $(PLUGIN_SOURCES)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "torch==2.13.0"
	$(BIN)/python -m pip install --quiet -e ".[dev,ray]"
	$(BIN)/python -m pip install --quiet --no-deps --force-reinstall ./plugins/msviper-gym-speedguard
	$(BIN)/python -m pip install --quiet --no-deps --force-reinstall ./plugins/msviper-gym-lanechange
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/msviper demo

# ruff, then the import-linter contract of pyproject.toml: the package's layers import one way.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports

# The documentation site (mkdocs-material, from the dev extra): `make docs` builds it into site/
# (open site/index.html, or run `.venv/bin/mkdocs serve`); the test command builds it in strict
# mode, so a broken link, a broken anchor or a page missing from the nav fails `make test`.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

# (not --quiet: mkdocs counts only the warnings it logs, so a quiet strict build passes broken links)
docs-check: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

test: lint docs-check
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean-venv:
	rm -rf $(VENV)

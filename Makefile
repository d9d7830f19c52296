# gi-bench: `make demo` and `make test` set everything up themselves.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint perf clean

install: $(STAMP)

# Reinstall only when the project's metadata changes. torch is pinned to the CPU build on
# this disk and installed first, so nothing later can pull a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: install
	$(BIN)/gi-bench demo --out demo-data

test: install
	$(BIN)/python -m pytest -q

lint: install
	$(BIN)/ruff check .

perf: install
	$(BIN)/python perf/run_all.py

clean:
	rm -rf $(VENV) demo-data .pytest_cache

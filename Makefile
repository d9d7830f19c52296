# gi-bench: `make demo` and `make test` set everything up themselves.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

BROWSER_STAMP := $(VENV)/.browser

.PHONY: install browser demo test lint docs perf clean

install: $(STAMP)

# The leaderboard page is tested in real headless Chromium (Debian's `chromium`). Installed once with apt
# when missing and this is root; elsewhere install it yourself (or set GI_BENCH_SKIP_BROWSER=1 to skip
# those tests).
browser: $(BROWSER_STAMP)

$(BROWSER_STAMP): | $(STAMP)
	@if command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	   command -v google-chrome >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing chromium (apt) for the leaderboard page test"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) || \
	  echo "warning: could not install chromium; the browser test will fail (GI_BENCH_SKIP_BROWSER=1 skips it)"; \
	else echo "warning: no chromium found; install it (apt-get install chromium) or set GI_BENCH_SKIP_BROWSER=1"; fi
	touch $(BROWSER_STAMP)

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

# The suite runs on every core (pytest-xdist, one test file per worker so module fixtures are built once);
# PYTEST_WORKERS=0 runs it in this process.
PYTEST_WORKERS ?= auto
test: install browser
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadfile

lint: install
	$(BIN)/ruff check .

# docs/cli.md is generated from the parser (tests/test_cli_docs.py fails when it is out of date).
docs: install
	$(BIN)/python -m gi_bench.cli.docs > docs/cli.md.tmp && mv docs/cli.md.tmp docs/cli.md

perf: install
	$(BIN)/python perf/run_all.py

clean:
	rm -rf $(VENV) demo-data .pytest_cache

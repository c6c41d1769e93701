# udviz: `make run` serves the dashboard, `make test` runs the whole suite.
# Both create .venv with the system's Python 3.11+ and install the project into it.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
HOST   ?= 127.0.0.1
PORT   ?= 5006

.PHONY: run test lint bench tables clean

$(BIN)/python:
	$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "udviz needs Python >= 3.11"'
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -e .
	$(BIN)/python -c 'import udviz.sim, udviz.search; udviz.sim.warm_up(); udviz.search.warm_up()'
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -e '.[test]'
	$(BIN)/python -c 'import udviz.sim, udviz.search; udviz.sim.warm_up(); udviz.search.warm_up()'
	touch $@ $(VENV)/.installed

run: $(VENV)/.installed
	$(BIN)/panel serve apps/tune.py --address $(HOST) --port $(PORT) \
		--allow-websocket-origin=$(HOST):$(PORT) --allow-websocket-origin=localhost:$(PORT) \
		--check-unused-sessions 1000 --unused-session-lifetime 1000

# The browser tests drive Debian's Chromium; install it when it is missing and we may.
CHROMIUM ?= /usr/bin/chromium

test: $(VENV)/.installed-test
	@if [ ! -x "$(CHROMIUM)" ] && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "installing chromium for the browser tests"; \
		apt-get update -qq && apt-get install -y -qq chromium; \
	fi
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

lint: $(VENV)/.installed-test
	$(BIN)/ruff check .

bench: $(VENV)/.installed-test
	$(BIN)/python -m pip install -q -e '.[test,bench]'
	$(BIN)/python benchmarks/bench_design.py
	$(BIN)/python benchmarks/bench_sim.py
	$(BIN)/python benchmarks/bench_search.py
	$(BIN)/python benchmarks/bench_dashboard.py

tables: $(VENV)/.installed
	$(BIN)/python -m udviz.design.build_tables

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

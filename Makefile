# `make demo` and `make test` are the README's two commands: each creates .venv,
# installs the project in editable mode (with the test tools), then runs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/rdv up mixed --rrd out/demo-mixed.rrd --json out/demo-mixed.json
	$(BIN)/rdv up aircraft --rrd out/demo-aircraft.rrd --json out/demo-aircraft.json

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports --no-cache

bench: $(STAMP)
	$(BIN)/python bench/bench_guidance.py

clean:
	rm -rf $(VENV) out build *.egg-info

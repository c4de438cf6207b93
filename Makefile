# `make demo` and `make test` are the README's two commands: each creates .venv,
# installs the project in editable mode (with the test tools), then runs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench clean

# MAVProxy (the ground-station tests) hard-requires vtk, opencv and matplotlib on Linux,
# about 960 MB it never uses headless: it is installed without its dependencies, plus the
# few it imports (pymavlink, numpy and lxml come with the project).
MAVPROXY_LEAN := MAVProxy==1.8.75 pynmeagps pyserial defusedxml

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/python -m pip install --quiet --no-deps $(MAVPROXY_LEAN)
	$(BIN)/python -m rdv.math.kernels    # numba compiles the guidance kernels once, here
	touch $(STAMP)

demo: $(STAMP)
	mkdir -p out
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

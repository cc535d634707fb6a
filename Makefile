# salamander-rt — `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: install demo test bench lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,train]'
	touch $@

install: $(STAMP)

demo: install
	$(BIN)/salamander-rt run --backend sim --spine off --duration 24 --json logs/demo-spine-off.json
	$(BIN)/salamander-rt run --backend sim --spine sine --duration 24 --json logs/demo-spine-sine.json

test: install
	$(BIN)/python -m pytest

bench: install
	$(BIN)/python bench/sim_speed.py
	$(BIN)/python bench/bus_time.py
	$(BIN)/python bench/logging_cost.py

lint: install
	$(BIN)/ruff check salamander_rt tests bench scripts
	$(BIN)/ruff format --check salamander_rt tests bench scripts
	$(BIN)/mypy

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

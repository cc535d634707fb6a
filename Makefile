# salamander-rt — `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DEV_STAMP := $(VENV)/.installed-dev-stamp

.PHONY: install install-dev demo test test-unit test-fast test-bench bench bench-quick soak rehearsal lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# everything: the package with its dev, train (torch, SB3), ray and plant (pybullet) extras (demo, test, bench, lint)
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,train,ray,plant]'
	touch $(DEV_STAMP) $@

# what the developer tiers need: the package and its dev extra (pytest, hypothesis, linters), no torch or Ray
$(DEV_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

install: $(STAMP)

install-dev: $(DEV_STAMP)

demo: install
	$(BIN)/salamander-rt run --backend sim --spine off --duration 24 --json logs/demo-spine-off.json
	$(BIN)/salamander-rt run --backend sim --spine sine --duration 24 --json logs/demo-spine-sine.json
	@# the hybrid gait (Hildebrand legs + the learned ONNX spine policy) with the live view saved
	rm -rf logs/demo && $(BIN)/salamander-rt run --backend sim --spine policy --duration 24 --log logs/demo \
		--rerun save:logs/demo/live.rrd --json logs/demo/metrics.json
	$(BIN)/salamander-rt replay logs/demo/*-sim.mcap --save logs/demo/replay.rrd
	$(BIN)/salamander-rt compare logs/demo/*-sim.mcap --save logs/demo/compare.rrd --json logs/demo/gaps.json
	@echo "open the recording: $(BIN)/rerun logs/demo/live.rrd   (sim vs real: $(BIN)/rerun logs/demo/compare.rrd)"

# everything but the benchmark suite (tests/bench): the unit, sim and process tiers, slow runs included (CI)
test: install
	$(BIN)/python -m pytest -m "not bench"

# tests/unit: no MuJoCo, no processes, no torch or Ray (tests/conftest.py fails a test that imports or starts one)
test-unit: install-dev
	$(BIN)/python -m pytest tests/unit

# the developer loop: tests/unit and the in-process twin (tests/sim) without the runs of 20 s or more (`slow`);
# on the dev extra the tests that need the train extra are skipped (they run once `make install` has put it in)
test-fast: install-dev
	$(BIN)/python -m pytest tests/unit tests/sim -m "not slow"

# tests/bench: the benchmark suite's quick mode end to end (about 7 min): every row reported, the report's figures
# checked for consistency (numbers with units, ratios, marks against goals), not judged
test-bench: install
	$(BIN)/python -m pytest -m bench

# every benchmark, one table, bench/results.md (50.8 min in the stored run of 2026-12-18; the HIL lateness row runs 10 min)
bench: install
	$(BIN)/python -m bench --out bench/results.md

# the same benchmarks with short runs (about 7 min on the quiet 2-core VM: bench/__main__.py; rough figures, nothing written)
bench-quick: install
	$(BIN)/python -m bench --quick

# SOAK_MIN minutes of HIL (default 120, the committed report's run; `make soak SOAK_MIN=15` for a shorter one) against dropped and
# corrupted replies, mocap outages, a servo brown-out and the adapter unplugged and plugged back, the log
# rotated every 10 min: bench/soak.md, every claim computed from the run's own data (bench/soak_report.py)
SOAK_MIN ?= 120
soak: install
	$(BIN)/python -m bench.soak --minutes $(SOAK_MIN) --rotate-s 600 --out bench/soak.md

# the sim-to-real rehearsal: the plant stands in for the robot through the whole lab loop (HIL runs, twin
# identified from them, CPG spine trained on the identified twin, judged on the plant); resumable, hours on 2 cores
REHEARSAL_OUT ?= logs/rehearsal
rehearsal: install
	$(BIN)/python scripts/rehearsal.py --out $(REHEARSAL_OUT)

lint: install
	$(BIN)/ruff check salamander_rt tests bench scripts
	$(BIN)/ruff format --check salamander_rt tests bench scripts
	$(BIN)/mypy
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

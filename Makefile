# usv-companion: the two commands of the README, and the set-up they share.
#   make demo   the main job: SITL + daemon on loopback, follow a mission, report, plot
#   make test   set up and run the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
MISSION ?= missions/paper-case1-circle.yaml
OUT ?= out
# The oldest Python the package supports, read from pyproject.toml's requires-python (">=X.Y").
MIN_PYTHON := $(shell sed -n 's/^requires-python *= *">= *\([0-9.]*\)".*/\1/p' pyproject.toml)
# What identifies an interpreter: its version and its installation (a venv reports the
# interpreter it was built from as sys.base_prefix).
PY_ID := import sys; print(sys.version.split()[0], sys.base_prefix)

# The real autopilot (ArduPilot Rover SITL) beside the checkout, when it is there: the
# `ardupilot` tests use it, and skip with the reason where it is absent.
ARDUPILOT_DIR := $(abspath ../shared/ardupilot)
ifneq ($(wildcard $(ARDUPILOT_DIR)/ardurover),)
export ARDUPILOT_SITL ?= $(ARDUPILOT_DIR)
endif

.PHONY: setup venv-check demo test lint bench clean

# A .venv built by another interpreter (an earlier `make PYTHON=python3.10`, a Python upgrade, a
# copied tree) is removed, so the stamp rule below rebuilds it from $(PYTHON). $(PYTHON) itself
# must satisfy requires-python: refuse it before creating anything.
venv-check:
	@want=$$($(PYTHON) -c '$(PY_ID)' 2>/dev/null) || { \
	  echo "make: cannot run PYTHON=$(PYTHON); install Python >= $(MIN_PYTHON) or pass PYTHON=..." >&2; exit 1; }; \
	if ! $(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] < tuple(map(int, "$(MIN_PYTHON)".split("."))))'; then \
	  echo "make: PYTHON=$(PYTHON) is Python $${want%% *}; usv-companion needs Python >= $(MIN_PYTHON) (requires-python in pyproject.toml). Try PYTHON=python$(MIN_PYTHON)" >&2; exit 1; fi; \
	if [ -e $(VENV) ]; then \
	  have=$$($(BIN)/python -c '$(PY_ID)' 2>/dev/null || echo "a broken interpreter"); \
	  if [ "$$have" != "$$want" ]; then \
	    echo "make: $(VENV) was built from Python $$have, not from PYTHON=$(PYTHON) ($$want): rebuilding it" >&2; \
	    rm -rf $(VENV); fi; fi

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); exit 1; }
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: venv-check
	@$(MAKE) --no-print-directory -q $(STAMP) || $(MAKE) --no-print-directory $(STAMP)

demo: setup
	mkdir -p $(OUT)
	$(BIN)/usv-companion demo $(MISSION) --plot $(OUT)/demo.png --log $(OUT)/demo.csv

lint: setup
	$(BIN)/ruff check .

# pytest exits 5 when it collected no test: that is a failure here, not a pass.
# The suite mostly waits in real time (daemons, usv-sitl and ArduPilot on loopback), so it runs
# more workers than cores: TEST_WORKERS. They take the tests one at a time in the order
# tests/conftest.py gives (the long ones first), the tests sharing a module fixture together
# (loadgroup). Eight: the five longest (ArduPilot, a minute or more of real time each, little
# CPU) and the CPU-heavy group each hold a worker from the start, and two more take the other
# real-time tests meanwhile, so the CPU is busy while the autopilot runs. The suite starts a
# few hundred Python processes; with PYTHONDONTWRITEBYTECODE set each would compile the
# project's modules again, so the test run writes bytecode, into .venv/pycache (`make clean`
# removes it with the venv). Most of those processes fork from one interpreter per worker that
# has imported numpy and the MAVLink dialect already (tests/support/zygote.py).
TEST_WORKERS ?= 8
test: setup lint
	@PYTHONDONTWRITEBYTECODE= PYTHONPYCACHEPREFIX=$(abspath $(VENV))/pycache \
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder \
	  -p no:cacheprovider; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	exit $$rc

bench: setup
	$(BIN)/python benchmarks/bench_core.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache

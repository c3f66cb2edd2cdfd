# Two front-door targets: `make run` (SITL vehicle + control loop + TUI) and
# `make test` (lint, the test suite, the docs built strictly). Each creates or updates the
# local virtual environment itself.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

MAVPROXY := $(VENV)/.mavproxy

.PHONY: run test test-fast lint typecheck docs docs-generate bench experiment experiment-multi study clean

# The suite in parallel: one worker per core of a CI machine (2), each taking whole groups
# (a test module, or every firmware test: tests/conftest.py); three took as long, each test
# slower. PYTEST_WORKERS=0 runs it serially.
PYTEST_WORKERS ?= 2
PARALLEL := $(if $(filter 0,$(PYTEST_WORKERS)),,-n $(PYTEST_WORKERS) --dist loadgroup)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,fast,analysis,docs,cluster]'
	touch $(STAMP)

# MAVProxy headless (for the router test), without its 1 GB of GUI dependencies
# (vtk, opencv, matplotlib wx): its pure-Python wheel with --no-deps plus what the
# router needs. If it cannot be installed, the router test skips and says why.
$(MAVPROXY): $(STAMP)
	-$(BIN)/pip install --quiet pyserial defusedxml pynmeagps && $(BIN)/pip install --quiet --no-deps mavproxy && touch $(MAVPROXY)

run: $(STAMP)
	$(BIN)/groundstation

# The real-time tests (the ArduSub firmware, the CPU-load test, sensor rates: tests/conftest.py)
# run one at a time beside the parallel part (tests/suite.py): they wait on clocks they do not
# own and take about half a core. Each part ends with its 25 slowest tests.
test: $(STAMP) $(MAVPROXY) lint typecheck docs
	$(BIN)/python -m tests.suite --workers $(PYTEST_WORKERS) --realtime-log $(VENV)/realtime-tests.log

# The quick loop while developing: unit, contract, architecture and command-line tests.
test-fast: $(STAMP)
	$(BIN)/python -m pytest $(PARALLEL) -q tests/unit tests/contract tests/test_architecture.py tests/test_cli_checks.py

# Static checks: ruff's lint and its formatter (configured in pyproject.toml).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Static types (mypy, configured in pyproject.toml: the loop's packages).
typecheck: $(STAMP)
	$(BIN)/mypy

# The documentation site (MkDocs, Material) into site/; --strict: a broken link or anchor, or a
# page missing from the navigation, fails the build.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# Regenerate the pages written from the code (CLI, gains, log columns, benchmarks) and the TUI
# screenshot (the real app against a real loop and simulator, about a minute).
docs-generate: $(STAMP)
	$(BIN)/python docs/scripts/generate.py
	$(BIN)/python docs/scripts/screenshot.py

bench: $(STAMP)
	$(BIN)/groundstation bench --out out/bench

experiment: $(STAMP)
	$(BIN)/groundstation experiment --vehicle leonard --case nominal --case disturbed --controller pd --controller rpd --controller pid --seed 1 --out out/experiment

# The multi-axis case: the paper's depth profile with a turn to 90 deg and back, under the
# paper's heave disturbance and a constant 1 N m yaw moment; per-axis RMSE and a figure per axis.
experiment-multi: $(STAMP)
	$(BIN)/groundstation experiment --vehicle leonard --case disturbed_yaw --axes z,yaw --trajectory "paper+heading:15=90,45=0" --controller pd --controller rpd --controller pid --seed 1 --out out/experiment-multi
study: $(STAMP)
	$(BIN)/groundstation study --tune 48 --out out/study

clean:
	rm -rf $(VENV) out build site *.egg-info

# One-command set-up, demo and tests. `make setup` is idempotent: it creates .venv once, installs the pinned
# requirements when requirements.txt changes, and rebuilds the workspace with colcon every time (seconds).
SHELL := /bin/bash
PY := .venv/bin/python
VENV_STAMP := .venv/.requirements-installed
# Every test run gets its own DDS domain and stays on this host, so tests never hear other processes.
TEST_ENV := ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$$(( ($$$$ % 200) + 1 ))

.PHONY: setup build demo test clean

setup: $(VENV_STAMP) build

$(VENV_STAMP): requirements.txt
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	touch $@

build: $(VENV_STAMP)
	$(PY) -m colcon build --base-paths src --event-handlers console_cohesion- summary- > log_colcon_build.txt 2>&1 \
	  || { cat log_colcon_build.txt; exit 1; }
	@echo "workspace built: install/ (executables in install/<pkg>/lib/<pkg>/)"

demo: setup
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) run_experiment.py --scenario all --controller all --duration 60 --out out/demo
	@cat out/demo/summary.md

test: setup
	$(TEST_ENV) $(PY) -m pytest -q src test

clean:
	rm -rf build install log log_colcon_build.txt out

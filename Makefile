# lat-tuning workspace. `make setup` is idempotent; every other target runs it first.
SHELL := /bin/bash
.SHELLFLAGS := -e -o pipefail -c
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.requirements-installed
# DDS stays on loopback; each run gets its own domain unless one is given.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell echo $$(( (RANDOM % 100) + 1 )))
ACTIVATE := . $(VENV)/bin/activate && . install/setup.sh
CACHE := .cache

.PHONY: setup build tune test lint bench clean bags dataset clean-numba

setup: $(STAMP) build

$(STAMP): requirements.txt
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt
	touch $(STAMP)

build: $(STAMP)
	. $(VENV)/bin/activate && colcon build --symlink-install --event-handlers console_direct- 2>&1 \
	  | grep -v 'byte-compiling is disabled' || true
	test -x install/lat_sim/lib/lat_sim/evaluate

# The main job: tune the planner to the paper's DCFP set A on the bundled bags
# (prepared in memory, split by whole sections) and print the train/test table.
tune: setup
	$(ACTIVATE) && install/lat_tuner/lib/lat_tuner/tune --data bags --dcfp A --seed 1 \
	  --out out/tune
	@echo "report: out/tune/report.md, planner parameters: out/tune/tuned.yaml"

lint: setup
	$(VENV)/bin/ruff check src test
	$(VENV)/bin/mypy src/lat_planner/lat_planner src/lat_sim/lat_sim src/lat_tuner/lat_tuner

test: setup lint
	$(ACTIVATE) && python -m pytest

bench: setup
	$(ACTIVATE) && install/lat_tuner/lib/lat_tuner/bench

# Remake the committed sample bags (deterministic: byte-identical).
bags: setup
	rm -rf bags/synthetic_highway bags/udacity_hmb1 bags/comma2k19_example1
	$(ACTIVATE) && install/lat_sim/lib/lat_sim/make_bag synthetic -o bags/synthetic_highway \
	  --seed 1 --duration 90 && \
	  install/lat_sim/lib/lat_sim/make_bag udacity -o bags/udacity_hmb1 --seed 1 && \
	  install/lat_sim/lib/lat_sim/make_bag comma -o bags/comma2k19_example1 --seed 2

# The paper-size dataset (>= 927 s of sections, split 795/132 s) in the cache.
dataset: setup
	rm -rf $(CACHE)/dataset
	$(ACTIVATE) && install/lat_sim/lib/lat_sim/make_dataset -o $(CACHE)/dataset --seed 2025

clean: clean-numba
	rm -rf build install log $(CACHE)

# numba keys each cached kernel on its own file only: a kernel that calls a
# function of another file keeps the old callee after that file changes.
# The cache lives in a user folder (lat_planner.numba_cache); older checkouts kept
# it beside the sources, so both are cleared.
clean-numba:
	rm -rf "$${NUMBA_CACHE_DIR:-$${XDG_CACHE_HOME:-$$HOME/.cache}/lat_tuning/numba}"
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete

# reach_risk_ros: `make test` and `make demo` set up what is missing, then run.
#
# Setup is incremental (stamp files under .venv/.stamps): a second run with nothing changed
# reinstalls nothing. Needs python3.11 (with venv and headers), cmake and g++ on the machine.

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := test

PYTHON ?= python3.11
VENV := $(CURDIR)/.venv
VPY := $(VENV)/bin/python
STAMPS := $(VENV)/.stamps
MSG_BUILD := $(CURDIR)/build/reach_risk_msgs
MSG_SOURCES := msg_defs/CMakeLists.txt msg_defs/package.xml $(wildcard msg_defs/msg/*.msg)
PKG_SOURCES := setup.py setup.cfg package.xml
export PIP_DISABLE_PIP_VERSION_CHECK := 1
export AMENT_PREFIX_PATH := $(VENV)

.PHONY: test test-fast demo setup lint pytest check-tools clean distclean bags bench-table crosscheck

## test: set up, lint (ruff everywhere, mypy strict), run the full pytest suite (what CI runs)
test: setup lint pytest

## test-fast: set up, lint, then pytest without the `slow` mark and without test/system (inner loop)
test-fast: setup lint
	$(VPY) -m pytest -q -m "not slow" --ignore=test/system

## setup: .venv with pinned requirements, reach_risk_msgs built into it, the package installed
setup: check-tools $(STAMPS)/package

check-tools:
	@command -v $(PYTHON) >/dev/null 2>&1 || { \
	  echo "make: error: '$(PYTHON)' not found. Install Python 3.11 with venv and headers" \
	       "(Debian/Ubuntu: sudo apt install python3.11 python3.11-venv python3.11-dev)," \
	       "or run 'make PYTHON=/path/to/python3.11'." >&2; exit 1; }
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || { \
	  echo "make: error: '$(PYTHON)' is Python $$($(PYTHON) -c 'import sys; print(sys.version.split()[0])')," \
	       "not 3.11 (the ros-jazzy wheels are built for 3.11). Install python3.11 or set PYTHON=." >&2; exit 1; }
	@$(PYTHON) -c 'import sysconfig, os, sys; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' || { \
	  echo "make: error: Python 3.11 headers (Python.h) not found; the message build needs them" \
	       "(Debian/Ubuntu: sudo apt install python3.11-dev)." >&2; exit 1; }
	@command -v cmake >/dev/null 2>&1 || { \
	  echo "make: error: 'cmake' not found; it builds reach_risk_msgs (Debian/Ubuntu: sudo apt install cmake)." >&2; exit 1; }
	@command -v g++ >/dev/null 2>&1 || { \
	  echo "make: error: 'g++' not found; it compiles the message type support (Debian/Ubuntu: sudo apt install g++)." >&2; exit 1; }

$(VPY):
	@echo ">>> creating $(VENV)"
	$(PYTHON) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE

$(STAMPS)/requirements: requirements.txt constraints.txt | $(VPY)
	@echo ">>> installing pinned requirements into $(VENV)"
	$(VPY) -m pip install --quiet -r requirements.txt -c constraints.txt
	@mkdir -p $(STAMPS) && touch $@

$(STAMPS)/messages: $(MSG_SOURCES) $(STAMPS)/requirements
	@echo ">>> building reach_risk_msgs into $(VENV)"
	rm -rf $(MSG_BUILD) && mkdir -p $(MSG_BUILD) && touch $(CURDIR)/build/COLCON_IGNORE
	PATH="$(VENV)/bin:$$PATH" cmake -S msg_defs -B $(MSG_BUILD) -DCMAKE_BUILD_TYPE=Release \
	  -DCMAKE_INSTALL_PREFIX=$(VENV) -DCMAKE_PREFIX_PATH=$(VENV) \
	  -DPython3_EXECUTABLE=$(VPY) -DBUILD_TESTING=OFF > $(MSG_BUILD)/configure.log 2>&1 \
	  || { tail -40 $(MSG_BUILD)/configure.log; echo "make: error: cmake configure of msg_defs failed (log: $(MSG_BUILD)/configure.log)" >&2; exit 1; }
	PATH="$(VENV)/bin:$$PATH" cmake --build $(MSG_BUILD) -j2 > $(MSG_BUILD)/build.log 2>&1 \
	  || { tail -40 $(MSG_BUILD)/build.log; echo "make: error: building msg_defs failed (log: $(MSG_BUILD)/build.log)" >&2; exit 1; }
	cmake --install $(MSG_BUILD) > $(MSG_BUILD)/install.log 2>&1
	$(VPY) -c 'import reach_risk_msgs.msg'
	@mkdir -p $(STAMPS) && touch $@

$(STAMPS)/package: $(PKG_SOURCES) $(STAMPS)/messages
	@echo ">>> installing reach_risk_ros (editable) into $(VENV)"
	$(VPY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@echo ">>> compiling the SFRS kernel (numba cache, once)"
	$(VPY) -c 'from reach_risk_ros.core.sfrs.estimator import SfrsEstimator as E; from reach_risk_ros.core.sfrs.config import load_sfrs_config as s; E(s())'
	@echo ">>> compiling the BRS gate's lookup (numba cache, once; else at the node's first start)"
	$(VPY) -c 'from reach_risk_ros.core.brs.table import load_table, default_table_path as d; load_table(d()).lookup_one((10.0, 0.0, 0.0, 30.0, 30.0))'
	@echo ">>> compiling the predictor's fused forward and features (numba cache, once; about 15 s, else at the node's first start)"
	$(VPY) -c 'from reach_risk_ros.core.predict.online import OnlinePredictor as O; from reach_risk_ros.core.predict.checkpoint import load_checkpoint as L; from reach_risk_ros.core import resources as r; O(L(r.model_path("tlstma"), kind=None).model)'
	@mkdir -p $(STAMPS) && touch $@

## lint: ruff on everything, mypy (strict) on the package
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy reach_risk_ros

pytest: setup
	$(VPY) -m pytest -q --durations=25

## demo: set up, start the nodes, replay bags/cutin_30_25, print the timeline, write the figure
demo: setup
	$(VENV)/bin/reach-risk demo --out demo_out

## bench-table: fresh run of the benches the README quotes, rewrites its marked performance table
bench-table: setup
	$(VENV)/bin/reach-risk bench table --write README.md

## crosscheck: install the optional hj_reachability extra into .venv (jax CPU wheels, pinned in
## setup.py / constraints.txt) and cross-check the shipped BRS table (one thread, ~15-25 min here)
crosscheck: setup
	$(VPY) -m pip install --quiet --no-build-isolation -e '.[crosscheck]' -c constraints.txt
	mkdir -p out
	nice -n 10 $(VENV)/bin/reach-risk brs crosscheck --threads 1 --out out/crosscheck.json

## bags: regenerate the regression bags in bags/ byte for byte
bags: setup
	REACH_RISK=$(VENV)/bin/reach-risk bags/regenerate.sh

clean:
	rm -rf build install log .pytest_cache .mypy_cache .ruff_cache demo_out

distclean: clean
	rm -rf $(VENV)

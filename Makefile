# gait workspace. The two commands a new user needs: `make demo` and `make test`.
SHELL := /bin/bash
.DEFAULT_GOAL := help

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
VPY := $(VENV)/bin/python
DEPS_STAMP := $(VENV)/.deps-installed
BUILD_STAMP := install/.gait-built
SRC_FILES := $(shell find src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null)
RUN := tools/in_env

.PHONY: help setup demo demo-hosts test lint bench bench-keyframes soak bag clean distclean

help:
	@echo "make demo   - replay bags/default through the three nodes over DDS; outputs in out/demo/"
	@echo "make demo-hosts - the same with every node, the player and the recorder in a network namespace of its own"
	@echo "make test   - make lint, then the whole test suite (pytest)"
	@echo "make setup  - create .venv with pinned ROS 2 Jazzy wheels and colcon-build the workspace"
	@echo "make lint   - ruff and mypy (strict on the algorithm modules)"
	@echo "make bench  - benchmarks -> docs/benchmarks.md (MediaPipe baseline in its own .bench-venv)"
	@echo "make bench-keyframes - key frames and footprints on the real walks -> docs/keyframes.md"
	@echo "make soak   - 10 min live-chain load test at 30 fps, then a 10x burst -> docs/robustness.md"
	@echo "make bag    - regenerate bags/default from the project's own body and motion model"

setup: $(BUILD_STAMP)

$(DEPS_STAMP): requirements.txt tools/fix_ros_wheels.py
	@test -n "$(PYTHON)" || { echo "python3 (3.11) is required"; exit 1; }
	@if [ ! -x $(VPY) ]; then $(PYTHON) -m venv $(VENV) || { \
	  echo "could not create a venv: on Debian, apt-get install python3-venv"; exit 1; }; fi
	$(VPY) -m pip install --disable-pip-version-check -q --no-deps -r requirements.txt
	$(VPY) tools/fix_ros_wheels.py
	@touch $@

$(BUILD_STAMP): $(DEPS_STAMP) $(SRC_FILES)
	$(RUN) colcon build --symlink-install \
	  --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE=$(abspath $(VPY))
	@touch $@

demo: setup
	$(RUN) ros2 run gait_bringup demo

demo-hosts: setup
	$(RUN) ros2 run gait_bringup demo_hosts

test: lint
	$(RUN) python -m pytest

lint: setup
	$(RUN) ruff check src test tools
	$(RUN) mypy

bench: setup
	$(RUN) python -m gait_eval.bench

soak: setup
	$(RUN) python -m gait_eval.soak --burst

bag: setup
	$(RUN) ros2 run gait_sim make_bag -o bags/default

bench-keyframes: setup
	$(RUN) python -m gait_eval.bench_keyframes

include src/gait_eval/bench.mk

clean:
	rm -rf build install log out

distclean: clean
	rm -rf $(VENV)

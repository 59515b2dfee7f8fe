# edf_ros: `make setup` prepares everything in the repo (idempotent),
# `make test` runs lint and the whole suite, `make demo` runs the main job.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMPS := $(VENV)/.stamps
# Every process that starts rclpy here stays on loopback, in a domain of its own.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell echo $$(( $$$$ % 100 + 1 )))

INTERFACE_SOURCES := $(shell find edf_interfaces -type f 2>/dev/null)

.PHONY: setup test lint demo models clean

setup: $(STAMPS)/deps $(STAMPS)/interfaces $(STAMPS)/editable $(STAMPS)/kernel

$(STAMPS)/venv:
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "edf_ros needs Python >= 3.11")'
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	@touch $(VENV)/COLCON_IGNORE   # never let colcon crawl the wheels' package.xml files
	@mkdir -p $(STAMPS) && touch $@

$(STAMPS)/deps: requirements.txt constraints.txt $(STAMPS)/venv
	$(PY) -m pip install --quiet -r requirements.txt -c constraints.txt
	$(PY) tools/fix_ros_wheel_cmake.py
	@touch $@

$(STAMPS)/interfaces: $(INTERFACE_SOURCES) tools/build_interfaces.sh $(STAMPS)/deps
	tools/build_interfaces.sh
	@touch $@

$(STAMPS)/editable: setup.py setup.cfg package.xml $(STAMPS)/deps
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $@

# The C++ kernels of the descriptor field and the encoder's convolution (built into the
# venv, about 30 s each).
KERNEL_SOURCES := $(wildcard edf_ros/model/_*.cpp) edf_ros/model/_field_kernel.py edf_ros/model/_conv_kernel.py
$(STAMPS)/kernel: $(KERNEL_SOURCES) $(STAMPS)/editable
	$(PY) -c 'from edf_ros.model._conv_kernel import main; main()'
	@touch $@

lint: setup
	$(VENV)/bin/ruff check edf_ros test tools launch
	$(VENV)/bin/ruff format --check edf_ros test tools launch

test: setup lint
	$(VENV)/bin/pytest

# The main job: one full mug episode through the three ROS nodes (EPISODES=N for more).
EPISODES ?= 1
demo: setup
	$(PY) -m edf_ros.ros.demo --task mug --scenario full --episodes $(EPISODES)

# Regenerate the shipped models: 10 demonstrations and a training run per task.
# The plate tasks place with colour (config/model.yaml, section place_colour) and train
# their place model with config/train.yaml section place_plate_contact; the mug places
# with the peg's finer key field (section place_peg); the bottle picks reading the scene
# on three voxel grids (section pick_grids).
TASKS ?= mug bowl bottle
models: setup
	for task in $(TASKS); do \
	  plate="--model-section place=place_colour --train-section place=place_plate_contact"; \
	  case $$task in bowl) sections="$$plate";; bottle) sections="--model-section pick=pick_grids $$plate";; mug) sections="--model-section place=place_peg";; *) sections="";; esac; \
	  $(VENV)/bin/edf demos --task $$task --n 10 --mode rim --out data/demos/$$task && \
	  $(VENV)/bin/edf train --task $$task --demos data/demos/$$task --out models/$$task $$sections \
	    || exit 1; \
	done

clean:
	rm -rf build install log $(VENV)

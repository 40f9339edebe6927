# xr1: the two commands a new user needs are `make demo` and `make test`.
VENV   := .venv
PY     := $(VENV)/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test bench lint msgs clean

setup:            ## create .venv, install everything, build xr1_msgs (quick when done)
	@bash scripts/setup.sh

msgs:             ## rebuild xr1_msgs into .venv
	@bash scripts/build_msgs.sh

demo: setup       ## sim bridge + policy node, end to end, on the embedded default checkpoint
	$(PY) -m xr1_policy_node.demo

test: setup       ## the whole test suite (what CI runs)
	$(PY) -m pytest tests -q

bench: setup      ## benchmark figures and ratios; also writes bench/results.json
	$(PY) -m bench

lint: setup
	$(VENV)/bin/ruff check .

clean:
	rm -rf build $(VENV)

# xr1: the two commands a new user needs are `make demo` and `make test`.
VENV   := .venv
PY     := $(VENV)/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test bench lint msgs clean train-small eval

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

train-small: setup  ## record expert demos, train xr1-small from scratch (~45 min, 2 cores) -> checkpoints/xr1-small
	$(PY) -m xr1_policy_node.data record --sim-config checkpoints/sim_small.yaml --seeds 3000:3100 --out build/demos_lin
	$(PY) -m xr1_policy_node.train --data build/demos_lin --init xr1-small --out build/train_small/run_lin \
	  --cache build/train_small/cache_lin --steps 2500 --batch-size 16 --lr 1e-3 --seed 0 \
	  --ckpt-every 250 --val-every 250 --val-episodes 4 --keep-every 500 --max-minutes 20
	$(PY) -m xr1_policy_node.train --data build/demos_lin --init build/train_small/run_lin/last \
	  --out build/train_small/run_lin2 --cache build/train_small/cache_lin --steps 4000 --batch-size 16 \
	  --lr 5e-4 --warmup 50 --seed 1 --ckpt-every 250 --val-every 500 --val-episodes 4 \
	  --keep-every 1000 --max-minutes 22 --export checkpoints/xr1-small

eval: setup       ## 20 held-out seeds, sim in the loop, with the committed checkpoint -> build/eval
	$(PY) -m xr1_policy_node.eval --checkpoint checkpoints/xr1-small --sim-config checkpoints/sim_small.yaml --seeds 0:20 --out build/eval

lint: setup
	$(VENV)/bin/ruff check .

clean:
	rm -rf build $(VENV)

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
	$(PY) -m pytest tests -q --durations=30  # the slowest 30: where make test's time goes

bench: setup      ## benchmark figures and ratios; also writes bench/results.json
	$(PY) -m bench

# #15's recipe: the full task (checkpoints/sim_train.yaml = config/sim.yaml + training phrasings),
# the Markov expert, Qwen3's tokenizer, the release's DiT. Every step resumes after a kill.
# Review the evaluation before committing its output (checkpoints/README.md).
train-small: setup  ## record 240 Markov-expert demos of the full task (2 processes), train xr1-small in three stages -> checkpoints/xr1-small
	$(PY) -m xr1_policy_node.data record --sim-config checkpoints/sim_train.yaml --seeds 3000:3240 \
	  --noise 0.01 --workers 2 --out build/demos_v3
	$(PY) -m xr1_policy_node.train --data build/demos_v3 --init xr1-small --out build/train_small/run_v3 \
	  --cache build/train_small/cache_v3 --steps 7000 --batch-size 16 --lr 1e-3 --seed 0 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --keep-every 2000 --max-minutes 44 \
	  --early-frames 8 --early-weight 6 --freeze-embeddings
	# stage 2, the decision: first frames drawn 1500x (the cube is chosen there; see checkpoints/README.md)
	$(PY) -m xr1_policy_node.train --data build/demos_v3 --init build/train_small/run_v3/last \
	  --out build/train_small/run_v3_decision --cache build/train_small/cache_v3 --steps 1000 \
	  --batch-size 16 --lr 3e-4 --seed 0 --ckpt-every 500 --val-every 500 --val-episodes 8 \
	  --early-frames 1 --early-weight 1500 --freeze-embeddings
	# stage 3, the skill back: stage 1's sampling at a low learning rate
	$(PY) -m xr1_policy_node.train --data build/demos_v3 --init build/train_small/run_v3_decision/last \
	  --out build/train_small/run_v3_polish --cache build/train_small/cache_v3 --steps 1000 \
	  --batch-size 16 --lr 1e-4 --seed 0 --ckpt-every 500 --val-every 500 --val-episodes 8 \
	  --early-frames 8 --early-weight 6 --freeze-embeddings --export build/xr1-small-v3

eval: setup       ## 20 held-out seeds, sim in the loop, with the committed checkpoint -> build/eval
	$(PY) -m xr1_policy_node.eval --checkpoint checkpoints/xr1-small --sim-config checkpoints/sim_small.yaml --seeds 0:20 --out build/eval

lint: setup
	$(VENV)/bin/ruff check .

clean:
	rm -rf build $(VENV)

# xr1: the two commands a new user needs are `make demo` and `make test`.
VENV   := .venv
PY     := $(VENV)/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test bench lint msgs clean train-small train-full eval eval-small

setup:            ## create .venv, install everything, build xr1_msgs (quick when done)
	@bash scripts/setup.sh

msgs:             ## rebuild xr1_msgs into .venv
	@bash scripts/build_msgs.sh

demo: setup       ## sim bridge + policy node, end to end, on the embedded default checkpoint
	$(PY) -m xr1_policy_node.demo

test: setup       ## the whole test suite (what CI runs)
	$(PY) -m pytest tests -q --durations=30 --junitxml=build/test-results.xml  # per-test times (slowest 30 printed)

bench: setup      ## benchmark figures and ratios; also writes bench/results.json
	$(PY) -m bench

# The committed checkpoint's recipe (checkpoints/README.md): the two-slot task
# (checkpoints/sim_small.yaml, six training phrasings), the Markov expert, Qwen3's tokenizer,
# the release's DiT. Every step resumes after a kill. Review the evaluation, then copy
# build/xr1-small to checkpoints/xr1-small.
train-small: setup  ## record 240 Markov-expert demos of the two-slot task (2 processes), train xr1-small in four stages -> build/xr1-small
	$(PY) -m xr1_policy_node.data record --sim-config checkpoints/sim_small.yaml --seeds 3000:3240 \
	  --noise 0.01 --workers 2 --out build/demos_ts
	# stage 1, the skill: the first 8 frames of every episode drawn 6x as often
	$(PY) -m xr1_policy_node.train --data build/demos_ts --init xr1-small --out build/train_small/run_ts \
	  --cache build/train_small/cache_ts --steps 7000 --batch-size 16 --lr 1e-3 --seed 0 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --keep-every 2000 --max-minutes 55 \
	  --early-frames 8 --early-weight 6 --freeze-embeddings
	# stage 2, the decision: the demos' first frames drawn 1500x (the arm is chosen there)
	$(PY) -m xr1_policy_node.train --data build/demos_ts --norm-from-init \
	  --init build/train_small/run_ts/last --out build/train_small/run_ts_decision \
	  --cache build/train_small/cache_ts_decision --steps 1000 --batch-size 16 --lr 3e-4 --seed 0 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --early-frames 1 --early-weight 1500 \
	  --freeze-embeddings
	# stage 3, the skill back: stage 1's sampling at a low learning rate
	$(PY) -m xr1_policy_node.train --data build/demos_ts --init build/train_small/run_ts_decision/last \
	  --out build/train_small/run_ts_polish --cache build/train_small/cache_ts --steps 1000 \
	  --batch-size 16 --lr 1e-4 --seed 0 --ckpt-every 500 --val-every 500 --val-episodes 8 \
	  --early-frames 8 --early-weight 6 --freeze-embeddings --export build/train_small/xr1-small-velocity \
	  --export-noise-scale 0
	# stage 4, noise 1 and the prefix as served: the DiT predicts the clean chunk, with the
	# release's FFT-over-time loss; a clean prefix shows the chunk the robot was executing
	$(PY) -m xr1_policy_node.train --data build/demos_ts --norm-from-init \
	  --init build/train_small/xr1-small-velocity --out build/train_small/run_ts_sample \
	  --cache build/train_small/cache_ts --steps 2000 --batch-size 16 --lr 3e-4 --seed 3 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --early-frames 8 --early-weight 6 \
	  --freeze-embeddings --flow-prediction sample --loss release --prefix-source executed \
	  --prefix-ease 10 --export build/xr1-small --export-noise-scale 1

# The full task's recipe (checkpoints/README.md, "The decision first"): config/sim.yaml's
# randomisation, from the committed checkpoint, every stage co-trained on questions about the
# views and keeping its norm stats. It made checkpoints/xr1-small-full, the served default.
train-full: setup  ## record 240 full-task demos + 2000 paired first frames, train from checkpoints/xr1-small (about 200 min) -> build/xr1-small-full
	$(PY) -m xr1_policy_node.data record --sim-config checkpoints/sim_train.yaml --seeds 3000:3240 \
	  --noise 0.01 --workers 2 --out build/demos_full
	$(PY) -m xr1_policy_node.data record --sim-config checkpoints/sim_train_first_frames.yaml \
	  --seeds 20000:21000 --all-targets --max-frames 1 --workers 2 --out build/ff_pairs
	# stage 0, the decision first: 6000 steps of paired first frames alone (1000 + 2000 + 3000,
	# each with its own schedule, as measured in session 21); the questions name the task's cube
	$(PY) -m xr1_policy_node.train $(FF_DECISION) --init checkpoints/xr1-small --out build/train_full/run_ff1 \
	  --steps 1000 --seed 0
	$(PY) -m xr1_policy_node.train $(FF_DECISION) --init build/train_full/run_ff1/last --out build/train_full/run_ff2 \
	  --steps 2000 --seed 1
	$(PY) -m xr1_policy_node.train $(FF_DECISION) --init build/train_full/run_ff2/last --out build/train_full/run_ff3 \
	  --steps 3000 --seed 2 --threads 2
	# stage 1, the skill: reach a cube anywhere, from the decision stage's weights
	$(PY) -m xr1_policy_node.train --data build/demos_full --init build/train_full/run_ff3/last --norm-from-init \
	  --out build/train_full/run_skill --cache build/train_full/cache_full --steps 6000 --batch-size 16 \
	  --lr 5e-4 --seed 0 --ckpt-every 500 --val-every 500 --val-episodes 8 --keep-every 2000 \
	  --early-frames 8 --early-weight 6 --freeze-embeddings $(QUESTIONS)
	# stage 2, the decision again: the skill stage loses part of it (probe: 205 -> 172 / 310)
	$(PY) -m xr1_policy_node.train $(FF_DECISION) --init build/train_full/run_skill/last \
	  --out build/train_full/run_decision_long --steps 3000 --seed 0
	# stage 3, the skill back
	$(PY) -m xr1_policy_node.train --data build/demos_full --norm-from-init \
	  --init build/train_full/run_decision_long/last --out build/train_full/run_polish_long \
	  --cache build/train_full/cache_full --steps 1500 --batch-size 16 --lr 3e-4 --seed 0 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --early-frames 8 --early-weight 6 \
	  --freeze-embeddings $(QUESTIONS) --export build/xr1-small-full --export-noise-scale 1

# the view questions of every full-task stage: which cube, where, and where the named one is
QUESTIONS = --view-qa 1 --view-qa-where 0.5 --view-qa-target 0.6
# a decision stage: each paired scene's first frame drawn 1500x, lr 3e-4, the init's norm stats
FF_DECISION = --data build/ff_pairs --include-failed --min-samples 1 --norm-from-init \
	  --cache build/train_full/cache_ff --batch-size 16 --lr 3e-4 --ckpt-every 500 --val-every 500 \
	  --val-episodes 8 --early-frames 1 --early-weight 1500 --freeze-embeddings $(QUESTIONS)

# The served default (xr1_policy_node/served.py) on the full task, the default node config:
# two runs of 20 held-out seeds, as checkpoints/README.md reports them. CKPT= serves another.
CKPT ?= checkpoints/xr1-small-full
eval: setup       ## 2 x 20 held-out seeds of the full task (config/sim.yaml), sim in the loop, the served checkpoint -> build/eval
	$(PY) -m xr1_policy_node.eval --checkpoint $(CKPT) --sim-config config/sim.yaml --seeds 40:60 --phrasings all --out build/eval/run1
	$(PY) -m xr1_policy_node.eval --checkpoint $(CKPT) --sim-config config/sim.yaml --seeds 60:80 --phrasings all --out build/eval/run2

eval-small: setup ## 20 held-out seeds of the two-slot task (checkpoints/sim_small.yaml) with checkpoints/xr1-small -> build/eval_small
	$(PY) -m xr1_policy_node.eval --checkpoint checkpoints/xr1-small --sim-config checkpoints/sim_small.yaml --seeds 0:20 --phrasings all --out build/eval_small

lint: setup       ## ruff, and the import layers of pyproject.toml ([tool.importlinter], docs/ARCHITECTURE.md)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports

clean:
	rm -rf build $(VENV)

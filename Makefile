# xr1: the two commands a new user needs are `make demo` and `make test`.
VENV   := .venv
PY     := $(VENV)/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test bench lint msgs clean train-small train-small-derived train-full eval eval-expert eval-small eval-small-derived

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
	$(call SMALL_RECIPE,build/demos_ts,,build/train_small,,build/xr1-small)

# The same recipe on bags recorded as a teleoperator would: the bridge's topics only (no
# /xr1/action_chunk) and no exploration noise; every label is derived from the recorded motion
# through config/topic_maps/xr1_sim_teleop.yaml. Its runs so far fail the goal (first: noise
# 0.01, no label rules, 0 / 5; then this recipe, 2 / 40): checkpoints/README.md, "Derived labels
# beside chunk labels".
# Compare with `make eval-small-derived` (issue 35's derived- vs chunk-label table).
train-small-derived: setup  ## the train-small recipe, labels derived from the recorded motion -> build/xr1-small-derived
	$(call SMALL_RECIPE,build/demos_ts_teleop,--no-chunk-topic --noise 0,build/train_small_teleop,--topic-map config/topic_maps/xr1_sim_teleop.yaml,build/xr1-small-derived)

# $(1) demos, $(2) record flags, $(3) run directory, $(4) train flags, $(5) the exported policy
define SMALL_RECIPE
	$(PY) -m xr1_policy_node.data record --sim-config checkpoints/sim_small.yaml --seeds 3000:3240 \
	  --noise 0.01 --workers 2 --out $(1) $(2)
	# stage 1, the skill: the first 8 frames of every episode drawn 6x as often
	$(PY) -m xr1_policy_node.train --data $(1) $(4) --init xr1-small --out $(3)/run_ts \
	  --cache $(3)/cache_ts --steps 7000 --batch-size 16 --lr 1e-3 --seed 0 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --keep-every 2000 --max-minutes 55 \
	  --early-frames 8 --early-weight 6 --freeze-embeddings
	# stage 2, the decision: the demos' first frames drawn 1500x (the arm is chosen there)
	$(PY) -m xr1_policy_node.train --data $(1) $(4) --norm-from-init \
	  --init $(3)/run_ts/last --out $(3)/run_ts_decision \
	  --cache $(3)/cache_ts_decision --steps 1000 --batch-size 16 --lr 3e-4 --seed 0 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --early-frames 1 --early-weight 1500 \
	  --freeze-embeddings
	# stage 3, the skill back: stage 1's sampling at a low learning rate
	$(PY) -m xr1_policy_node.train --data $(1) $(4) --init $(3)/run_ts_decision/last \
	  --out $(3)/run_ts_polish --cache $(3)/cache_ts --steps 1000 \
	  --batch-size 16 --lr 1e-4 --seed 0 --ckpt-every 500 --val-every 500 --val-episodes 8 \
	  --early-frames 8 --early-weight 6 --freeze-embeddings --export $(3)/xr1-small-velocity \
	  --export-noise-scale 0
	# stage 4, noise 1 and the prefix as served: the DiT predicts the clean chunk, with the
	# release's FFT-over-time loss; a clean prefix shows the chunk the robot was executing
	$(PY) -m xr1_policy_node.train --data $(1) $(4) --norm-from-init \
	  --init $(3)/xr1-small-velocity --out $(3)/run_ts_sample \
	  --cache $(3)/cache_ts --steps 2000 --batch-size 16 --lr 3e-4 --seed 3 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --early-frames 8 --early-weight 6 \
	  --freeze-embeddings --flow-prediction sample --loss release --prefix-source executed \
	  --prefix-ease 10 --export $(5) --export-noise-scale 1
endef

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

# The full task's scripted expert through the node's executor runtime in lock step: the
# success rate over 40 seeds, which tests/sim/test_expert.py's 8 seeded episodes do not measure.
eval-expert: setup ## the full task's expert through the node, 40 seeds in lock step -> build/eval_expert/expert.json
	$(PY) -m xr1_policy_node.eval.expert_lockstep --sim-config config/sim.yaml --seeds 0:40 --out build/eval_expert/expert.json

eval-small: setup ## 20 held-out seeds of the two-slot task (checkpoints/sim_small.yaml) with checkpoints/xr1-small -> build/eval_small
	$(PY) -m xr1_policy_node.eval --checkpoint checkpoints/xr1-small --sim-config checkpoints/sim_small.yaml --seeds 0:20 --phrasings all --out build/eval_small

# Issue 35's table: the derived-label policy beside the chunk-label one, 20 + 20 seeds that
# neither was trained, tuned (100-109) or reported (0-19) on; training used 3000:3240.
eval-small-derived: setup  ## build/xr1-small-derived and checkpoints/xr1-small on the two-slot task's seeds 200:240 -> build/eval_small_derived
	$(PY) -m xr1_policy_node.eval --checkpoint build/xr1-small-derived --sim-config checkpoints/sim_small.yaml --seeds 200:220 --phrasings all --out build/eval_small_derived/derived_run1
	$(PY) -m xr1_policy_node.eval --checkpoint build/xr1-small-derived --sim-config checkpoints/sim_small.yaml --seeds 220:240 --phrasings all --out build/eval_small_derived/derived_run2
	$(PY) -m xr1_policy_node.eval --checkpoint checkpoints/xr1-small --sim-config checkpoints/sim_small.yaml --seeds 200:220 --phrasings all --out build/eval_small_derived/chunk_run1
	$(PY) -m xr1_policy_node.eval --checkpoint checkpoints/xr1-small --sim-config checkpoints/sim_small.yaml --seeds 220:240 --phrasings all --out build/eval_small_derived/chunk_run2

# The handover task (config/sim_whole.yaml, issue 36): the base drives to the table, one arm
# picks, hands the cube to the other, which places it. Its expert through the node's executor
# runtime in lock step, four runs of 10 seeds (each run's episodes in order: a seed's scene is
# drawn from (seed, episode id)), with the base path figures -> build/eval_whole. The runs are
# independent: `make -j4 eval-whole` runs them side by side.
WHOLE_RUNS = 0_10 10_20 20_30 30_40
eval-whole: $(foreach r,$(WHOLE_RUNS),build/eval_whole/expert_$(r).json) ## the handover task's expert through the node, 4 x 10 seeds in lock step, milestones and base tracking -> build/eval_whole
	$(PY) -m xr1_policy_node.sim_loop.eval.expert_lockstep --merge $^
build/eval_whole/expert_%.json: setup
	$(PY) -m xr1_policy_node.eval.expert_lockstep --sim-config config/sim_whole.yaml \
	  --seeds $(subst _,:,$*) --out $@

# Demonstrations of the handover task (HandoverExpert, 2 processes; existing bags are kept, so
# a killed run goes on where it stopped)
record-whole: setup ## record 240 handover-task demos (2 processes, resumable) -> build/demos_whole
	$(PY) -m xr1_policy_node.data record --sim-config config/sim_whole.yaml --seeds 3000:3240 \
	  --noise 0.01 --workers 2 --out build/demos_whole

# The handover task's policy, from the served checkpoint, in resumable stages (each --out holds
# its resumable state; --max-minutes ends a stage cleanly for the next session to go on). Its
# own norm stats: the earlier demos never move the base or the waist, so theirs are zero there.
# Not run yet (hours on the 2-core machine); evaluate with
#   python -m xr1_policy_node.eval.lockstep --checkpoint build/xr1-whole --sim-config config/sim_whole.yaml --episode-s 60
train-whole: record-whole ## record, then train xr1-whole in two resumable stages -> build/xr1-whole
	# stage 1, the skill: the whole episode, the first frames (the drive) drawn more often
	$(PY) -m xr1_policy_node.train --data build/demos_whole --init checkpoints/xr1-small-full \
	  --out build/train_whole/run_skill --cache build/train_whole/cache --steps 8000 --batch-size 16 \
	  --lr 5e-4 --seed 0 --ckpt-every 500 --val-every 500 --val-episodes 8 --keep-every 2000 \
	  --max-minutes 55 --early-frames 8 --early-weight 6 --freeze-embeddings
	# stage 2, noise 1 and the prefix as served (train-small's stage 4)
	$(PY) -m xr1_policy_node.train --data build/demos_whole --norm-from-init \
	  --init build/train_whole/run_skill/last --out build/train_whole/run_sample \
	  --cache build/train_whole/cache --steps 2000 --batch-size 16 --lr 3e-4 --seed 3 \
	  --ckpt-every 500 --val-every 500 --val-episodes 8 --max-minutes 55 --early-frames 8 \
	  --early-weight 6 --freeze-embeddings --flow-prediction sample --loss release \
	  --prefix-source executed --prefix-ease 10 --export build/xr1-whole --export-noise-scale 1

lint: setup       ## ruff, and the import layers of pyproject.toml ([tool.importlinter], docs/ARCHITECTURE.md)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports

clean:
	rm -rf build $(VENV)

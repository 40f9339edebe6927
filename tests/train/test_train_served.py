"""The committed checkpoints, served by the unchanged policy node, complete the sim task.

Bridge and node run as real processes over rclpy (the eval command's machinery), with the
default node params (config/node.yaml: a clean prefix of up to 6 committed actions; sampled
noise 1 from the checkpoint's config.json) on seeds no demonstration used (those were 3000+ and
20000+), the instruction naming the target cube in a training phrasing.

The served default, `checkpoints/xr1-small-full`, on the full task (config/sim.yaml): 10 seeds
at speed 1, as `make eval` serves it. Its rate on these seeds, measured through this test's
machinery (session 23, this 2-core machine): 6 / 10 at speed 1, and 8 / 15 on seeds 0-4 in
three runs at half speed. At p = 0.55 per episode a gate of 3 of 5 would fail about 40 % of
runs; 3 of 10 fails about 3 %. Its success rate is what `make eval` measures (30 / 40 on seeds
40-79); this test guards the serving path, where a broken one places nothing.

The two-slot checkpoint, `checkpoints/xr1-small` (37 / 40 held out), on its task variant
(checkpoints/sim_small.yaml): 5 seeds, 3 of 5, a sharper gate on the same path. It runs at half
speed: on this machine the node's inference p50 has ranged from 49-76 ms to 115-140 ms on slower
days, and at that latency placing failed more often (the earlier, stage-3 checkpoint once made
2 / 5 in CI). That the node keeps up in real time is asserted in tests/node (speed 1).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from xr1_policy_node import served
from xr1_policy_node.sim_loop.eval.run import EvalOptions, evaluate, summarise, table

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def _served_episodes(tmp_path, **options):
    assert (ROOT / options["checkpoint"] / "model.safetensors").is_file(), \
        "the trained checkpoint is not committed"
    outcomes = evaluate(EvalOptions(log_dir=str(tmp_path / "logs"), **options))
    text = table(outcomes, summarise(outcomes))
    print(text)
    assert len(outcomes) == len(options["seeds"])
    # the instruction decides: the task names the cube it asks for (a training phrasing)
    for o in outcomes:
        assert o.target in o.instruction.split(), o.instruction
    return outcomes, text


def test_served_default_succeeds_on_3_of_10_full_task_episodes(tmp_path):
    outcomes, text = _served_episodes(tmp_path, checkpoint=served.CHECKPOINT,
                                      sim_config=served.SIM_CONFIG, seeds=tuple(range(10)))
    assert sum(o.success for o in outcomes) >= 3, text


def test_two_slot_checkpoint_succeeds_on_3_of_5_seeded_episodes(tmp_path):
    outcomes, text = _served_episodes(tmp_path, checkpoint="checkpoints/xr1-small",
                                      sim_config="checkpoints/sim_small.yaml",
                                      seeds=(0, 1, 2, 3, 4), speed=0.5)
    assert sum(o.success for o in outcomes) >= 3, text

"""The committed checkpoint, served by the unchanged policy node, completes the sim task.

Bridge and node run as real processes over rclpy (the eval command's machinery), with the
default node params (config/node.yaml: a clean prefix of up to 6 committed actions; sampled
noise 1 from the checkpoint's config.json); 5 held-out seeds (the training demos used seeds 3000+), the
instruction naming the target cube in a training phrasing.

The sim runs at half speed. On this 2-core machine the node's inference p50 has ranged from
49-76 ms (the evaluations in checkpoints/README.md) to 115-140 ms on slower days. At that
latency placing failed more often (the earlier, stage-3 checkpoint once made 2 / 5 in CI), so
the outcome measured the machine rather than the checkpoint. At half speed inference measured 84-95 ms wall, about 45 ms of sim time.
That the node keeps up in real time is asserted in tests/node (speed 1).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from xr1_policy_node.eval.run import EvalOptions, evaluate, summarise, table

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def test_committed_checkpoint_succeeds_on_3_of_5_seeded_episodes(tmp_path):
    ckpt = ROOT / "checkpoints/xr1-small"
    assert (ckpt / "model.safetensors").is_file(), "the trained checkpoint is not committed"
    outcomes = evaluate(EvalOptions(checkpoint=str(ckpt), seeds=(0, 1, 2, 3, 4), speed=0.5,
                                    log_dir=str(tmp_path / "logs")))
    summary = summarise(outcomes)
    print(table(outcomes, summary))
    assert len(outcomes) == 5
    assert sum(o.success for o in outcomes) >= 3, table(outcomes, summary)
    # the instruction decides: the cube that was placed is the one it named (in one of the
    # task's training phrasings)
    for o in outcomes:
        assert o.target in o.instruction.split(), o.instruction

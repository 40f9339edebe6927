"""The lock-step evaluator: the node's runtime and the sim on one clock (eval/lockstep.py).

Its episodes with the committed checkpoints (milestones, the named cube, the clean prefix in
steady state) are the success gates in test_train_served.py."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from xr1_policy_node.sim_loop.eval.lockstep import (
    LockstepOutcome,
    checkpoint_with_noise,
    jerk_figures,
    summary_table,
)
from xr1_policy_node.sim_loop.eval.run import MILESTONES

ROOT = Path(__file__).resolve().parents[2]
CKPT = ROOT / "checkpoints/xr1-small"


def test_jerk_of_a_cubic_is_its_third_derivative():
    dt = 0.01
    t = np.arange(50)[:, None] * dt
    pos = np.hstack([2.0 * t ** 3, 0.5 * t])  # jerk 12 and 0 rad/s^3
    rms, at_splice = jerk_figures(pos, [10, 20], dt)
    assert at_splice == pytest.approx(12.0, rel=1e-6)
    assert rms == pytest.approx(np.sqrt((12.0 ** 2) / 2), rel=1e-6)
    step = pos.copy()
    step[30:, 1] += 0.01  # a 1 cm jump at tick 30: the splice there shows it
    assert jerk_figures(step, [30], dt)[1] > 1e3 * at_splice


def test_noise_override_is_a_copy_and_leaves_the_checkpoint_alone():
    before = json.loads((CKPT / "config.json").read_text())["config"]["noise_scale"]
    with checkpoint_with_noise(str(CKPT), 0.25) as ckpt:
        assert json.loads((Path(ckpt) / "config.json").read_text())["config"]["noise_scale"] == 0.25
        assert (Path(ckpt) / "model.safetensors").resolve() == (CKPT / "model.safetensors").resolve()
    assert not Path(ckpt).exists()
    assert json.loads((CKPT / "config.json").read_text())["config"]["noise_scale"] == before
    with checkpoint_with_noise(str(CKPT), None) as same:
        assert same == str(CKPT)


def test_summary_says_how_near_the_failures_came_on_which_arm_and_to_which_cube():
    def outcome(success, closest, moved, other=300.0):
        return LockstepOutcome(0, "red", "", success, dict.fromkeys(MILESTONES, success), 10.0, 5,
                               1.0, 1.0, (), (3,), closest, "left", moved, other)

    row = summary_table({"x": [outcome(True, 2.0, "left"), outcome(False, 90.0, "left", 20.0),
                               outcome(False, 210.0, "right"), outcome(False, 100.0, "right")]})
    cells = [c.strip() for c in row.splitlines()[-1].split("|")[1:-1]]
    assert cells[:2] == ["x", "1 / 4"]
    assert cells[6:8] == ["100", "1 / 3"]  # the failures' median closest; one on the expert's arm
    assert cells[8] == "1 / 3"  # one failure came nearer the other cube than the named one

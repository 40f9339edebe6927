"""A plan's segments sampled with minimum jerk (the sim expert) or constant speed (the linear
expert of the demo recorder): one sampler, two easings."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.expert_plan import EEPose, Waypoint, sample_plan
from xr1_policy_node.sim_loop.expert_linear import sample_linear

PLAN = [Waypoint(0.0, EEPose(np.zeros(3), np.eye(3)), 0.04, "start"),
        Waypoint(2.0, EEPose(np.array([0.2, 0.0, 0.0]), np.eye(3)), 0.0, "reach")]


@pytest.mark.parametrize("t", [0.0, 0.5, 1.0, 1.5])
def test_constant_speed_and_minimum_jerk_share_ends_and_differ_inside(t):
    u = t / 2.0
    lin_pose, lin_grip, phase = sample_linear(PLAN, t)
    mj_pose, mj_grip, _ = sample_plan(PLAN, t)
    assert lin_pose.pos[0] == pytest.approx(0.2 * u) and lin_grip == pytest.approx(0.04 * (1 - u))
    s = 10 * u**3 - 15 * u**4 + 6 * u**5  # minimum jerk progress
    assert mj_pose.pos[0] == pytest.approx(0.2 * s) and mj_grip == pytest.approx(0.04 * (1 - s))
    assert phase == ("start" if t == 0.0 else "reach")


def test_after_the_last_waypoint_both_hold_it_and_say_done():
    for sample in (sample_linear, sample_plan):
        pose, grip, phase = sample(PLAN, 3.0)
        assert pose.pos[0] == pytest.approx(0.2) and grip == 0.0 and phase == "done"

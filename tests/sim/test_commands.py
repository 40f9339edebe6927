"""Command validation and JTC-style trajectory following, without physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.commands import (
    CommandRejected,
    JointLimits,
    TrajectoryPoint,
    validate_trajectory,
    validate_twist,
)
from sim_bridge.follower import TrajectoryFollower

LIMITS = JointLimits({"a": -1.0, "b": 0.0}, {"a": 1.0, "b": 0.09}, {"a": 2.0, "b": 0.2})
BASE = ("base_x", "base_y", "base_yaw")


def P(pos, t, vel=(), acc=()):  # noqa: N802 - reads like the message
    return TrajectoryPoint(pos, vel, acc, t)


@pytest.mark.parametrize(
    ("names", "points", "category", "words"),
    [
        (["a", "zz"], [P([0, 0], 0.1)], "unknown_joint", "zz"),
        (["base_x"], [P([0], 0.1)], "velocity_joint", "cmd_vel"),
        ([], [P([], 0.1)], "malformed", "no joint_names"),
        (["a", "a"], [P([0, 0], 0.1)], "malformed", "twice"),
        (["a", "b"], [P([0], 0.1)], "malformed", "1 positions for 2 joints"),
        (["a", "b"], [P([0, 0], 0.1, vel=[0])], "malformed", "velocities"),
        (["a"], [P([math.nan], 0.1)], "non_finite", "NaN"),
        (["a"], [P([0.1], 0.1, vel=[math.inf])], "non_finite", "inf"),
        (["a"], [P([0.1], math.nan)], "non_finite", "NaN"),
        (["a"], [P([1.5], 0.1)], "out_of_range", "a = 1.5"),
        (["b"], [P([-0.01], 0.1)], "out_of_range", "b"),
        (["a"], [P([0.1], 0.1, vel=[3.0])], "out_of_range", "velocity"),
        (["a"], [P([0.1], 0.2), P([0.2], 0.2)], "bad_timing", "not after"),
        (["a"], [P([0.1], 0.3), P([0.2], 0.2)], "bad_timing", "not after"),
        (["a"], [P([0.1], -0.1)], "bad_timing", "negative"),
    ],
)
def test_bad_trajectories_are_rejected_with_a_reason(names, points, category, words):
    with pytest.raises(CommandRejected) as info:
        validate_trajectory(names, points, LIMITS, BASE)
    assert info.value.category == category
    assert words in str(info.value)


def test_good_trajectory_subset_of_joints_is_accepted():
    traj = validate_trajectory(["b"], [P([0.05], 0.1), P([0.08], 0.3)], LIMITS, BASE)
    assert traj.joint_names == ("b",)
    np.testing.assert_allclose(traj.times, [0.1, 0.3])
    assert traj.velocities is None


def test_twist_validation():
    assert validate_twist(0.1, -0.2, 0.5, (0.5, 0.5, 1.0)).vy == -0.2
    for bad in ((math.nan, 0, 0), (0, math.inf, 0), (0.6, 0, 0), (0, 0, -1.1)):
        with pytest.raises(CommandRejected):
            validate_twist(*bad, (0.5, 0.5, 1.0))


def _follower() -> TrajectoryFollower:
    return TrajectoryFollower(("a", "b"), np.array([0.0, 0.04]), np.array([-1.0, 0.0]),
                              np.array([1.0, 0.09]))


def test_follower_interpolates_linearly_from_the_setpoint_and_holds_the_end():
    f = _follower()
    f.accept(validate_trajectory(["a"], [P([0.5], 1.0)], LIMITS, BASE), now=2.0)
    np.testing.assert_allclose(f.update(2.0), [0.0, 0.04])
    np.testing.assert_allclose(f.update(2.5), [0.25, 0.04])
    np.testing.assert_allclose(f.update(3.5), [0.5, 0.04])
    assert not f.active
    np.testing.assert_allclose(f.update(10.0), [0.5, 0.04])


def test_follower_cubic_passes_points_with_their_velocities_and_stays_in_range():
    f = _follower()
    pts = [P([0.9], 0.5, vel=[1.9]), P([1.0], 1.0, vel=[0.0])]
    f.accept(validate_trajectory(["a"], pts, LIMITS, BASE), now=0.0)
    np.testing.assert_allclose(f.update(0.5)[0], 0.9)
    assert f.setpoint_velocity[0] == pytest.approx(1.9)
    samples = [f.update(t)[0] for t in np.linspace(0.5, 1.0, 51)]
    assert max(samples) <= 1.0  # the Hermite overshoot is clamped into the range


def test_follower_stamped_start_and_replacement():
    f = _follower()
    f.accept(validate_trajectory(["a"], [P([0.5], 1.0)], LIMITS, BASE, start_time=5.0), now=4.0)
    np.testing.assert_allclose(f.update(4.5), [0.0, 0.04])  # not started yet
    np.testing.assert_allclose(f.update(5.5), [0.25, 0.04])
    # a new command replaces the old one, starting from the current setpoint
    f.accept(validate_trajectory(["a"], [P([-0.25], 0.5)], LIMITS, BASE), now=5.5)
    np.testing.assert_allclose(f.update(5.75), [0.0, 0.04])
    # JTC: an empty trajectory stops where the setpoint is
    f.accept(validate_trajectory(["a"], [], LIMITS, BASE), now=5.75)
    np.testing.assert_allclose(f.update(9.0), [0.0, 0.04])


def test_follower_rate_limits_a_jump_to_the_velocity_limit():
    f = TrajectoryFollower(("a",), np.array([0.0]), np.array([-1.0]), np.array([1.0]),
                           velocity=np.array([2.0]))
    f.update(0.0)
    f.accept(validate_trajectory(["a"], [P([1.0], 0.01)], LIMITS, BASE), now=0.0)
    for k in range(1, 60):
        f.update(k * 0.01)
        assert f.setpoint[0] == pytest.approx(min(1.0, 0.02 * k))  # 2 rad/s, not a step
    assert f.rate_limited > 0 and not f.active

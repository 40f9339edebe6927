"""goal_outcome: when an execute_instruction goal ends, and why (no ROS graph needed)."""

from __future__ import annotations

import pytest
from xr1_msgs.action import ExecuteInstruction

from xr1_policy_node.runtime.modes import Mode, StatusSnapshot
from xr1_policy_node.task_action import GoalRun, from_duration, goal_outcome, to_duration

Result = ExecuteInstruction.Result
NAN = float("nan")


def snap(episode=3, mode=Mode.RUNNING, estop=False, instruction="wave") -> StatusSnapshot:
    return StatusSnapshot(0.0, mode, instruction, episode, False, estop, 0, 0, 5, 0, 0, 0, 0,
                          NAN, NAN, NAN, NAN, NAN, NAN, ())


def run(limit=0.0) -> GoalRun:
    return GoalRun("wave", episode_id=3, started=10.0, time_limit=limit, chunks_at_start=5)


def test_a_running_goal_goes_on():
    assert goal_outcome(run(), 100.0, snap(), False, True) is None  # no limit: runs on
    assert goal_outcome(run(5.0), 14.9, snap(), False, True) is None


@pytest.mark.parametrize("case, args, outcome", [
    ("cancel", (run(5.0), 20.0, snap(), True, True), Result.OUTCOME_CANCELED),
    ("replaced", (run(), 11.0, snap(episode=4, instruction="other"), False, True),
     Result.OUTCOME_REPLACED),
    ("estop", (run(), 11.0, snap(mode=Mode.ESTOP, estop=True), False, True),
     Result.OUTCOME_ABORTED),
    ("deactivated", (run(), 11.0, snap(), False, False), Result.OUTCOME_ABORTED),
    ("timeout", (run(5.0), 15.0, snap(), False, True), Result.OUTCOME_TIMED_OUT),
])
def test_each_way_a_goal_ends(case, args, outcome):
    verdict = goal_outcome(*args)
    assert verdict is not None and verdict[0] == outcome, (case, verdict)
    assert verdict[1]  # always a reason


def test_success_wins_over_a_timeout_in_the_same_check_and_a_cancel_over_both():
    r = run(5.0)
    r.success_seen = True
    assert goal_outcome(r, 15.0, snap(), False, True)[0] == Result.OUTCOME_SUCCEEDED
    assert goal_outcome(r, 15.0, snap(), True, True)[0] == Result.OUTCOME_CANCELED


def test_durations_round_trip():
    for s in (0.0, 0.25, 1.5, 1234.000001):
        assert abs(from_duration(to_duration(s)) - s) < 1e-9
    assert from_duration(to_duration(-1.0)) == 0.0

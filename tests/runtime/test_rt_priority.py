"""Priorities of the node's threads (runtime/rt_priority.py): the callback thread below the control thread, and
inference never SCHED_FIFO, even when started from a SCHED_FIFO thread (it inherits it)."""

from __future__ import annotations

import os
import threading
import time

import pytest

from xr1_policy_node.kinematics.names import ROBOT_YAML
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.jobs import PolicySpec
from xr1_policy_node.runtime.observation import CAMERA_KEYS
from xr1_policy_node.runtime.rt_priority import request_fifo
from xr1_policy_node.runtime.worker import READY, ProcessWorker, ThreadWorker

SPEC = PolicySpec(robot_description=str(ROBOT_YAML), scripted="wave")


@pytest.mark.parametrize("changes, why", [
    ({"executor_priority": 50}, "below control_priority"),
    ({"executor_priority": 60, "control_priority": 20}, "below control_priority"),
    ({"executor_priority": 100}, "0..99"),
    ({"executor_priority": -2}, "0..99"),
])
def test_an_executor_priority_at_or_above_the_tick_is_refused(changes, why):
    with pytest.raises(ValueError, match=f"executor_priority.*{why}"):
        NodeConfig(**changes)


def test_with_normal_control_scheduling_any_executor_priority_is_accepted():
    assert NodeConfig(control_priority=0, executor_priority=10).executor_priority == 10


def _started_from_a_fifo_thread(make):
    """make() run in a thread that asked for SCHED_FIFO 10; (worker, refusal or "")."""
    out: dict = {}

    def run():
        out["refused"] = request_fifo(10)
        out["worker"] = make()

    t = threading.Thread(target=run)
    t.start()
    t.join()
    return out["worker"], out["refused"]


def _wait_ready(worker, timeout=60.0):
    end = time.monotonic() + timeout
    while worker.state != READY:
        assert time.monotonic() < end, worker.error
        worker.poll()
        time.sleep(0.02)


def test_inference_threads_and_processes_run_at_normal_priority():
    for make, tid in ((lambda: ThreadWorker(SPEC), lambda w: w._thread.native_id),
                      (lambda: ProcessWorker(SPEC, CAMERA_KEYS, (32, 32)), lambda w: w.pid)):
        worker, refused = _started_from_a_fifo_thread(make)
        try:
            _wait_ready(worker)
            if refused:  # this machine grants no SCHED_FIFO: nothing could be inherited
                assert refused.startswith("SCHED_FIFO 10 refused")
            assert os.sched_getscheduler(tid(worker)) == os.SCHED_OTHER
        finally:
            worker.close()


def test_auto_turns_both_on_with_four_cpus_and_off_below_saying_why():
    from xr1_policy_node.runtime.config import resolve_auto

    cfg = NodeConfig()  # the defaults: cameras_in_worker "auto", executor_priority -1 (auto)
    cams, prio, why = resolve_auto(cfg, cpus=2)
    assert (cams, prio) == (False, 0) and "2 usable CPUs, < 4" in why
    cams, prio, why = resolve_auto(cfg, cpus=16)
    assert (cams, prio) == (True, 10) and "16 usable CPUs, >= 4" in why
    # explicit values stay as given, and say nothing
    assert resolve_auto(NodeConfig(cameras_in_worker="true", executor_priority=0), cpus=2) == (True, 0, "")
    # auto stays below the control thread's priority
    assert resolve_auto(NodeConfig(control_priority=5), cpus=8)[1] == 4
    with pytest.raises(ValueError, match="cameras_in_worker.*auto, true or false"):
        NodeConfig(cameras_in_worker="yes")


def test_the_switches_take_the_forms_users_type():
    from xr1_msgs_py.params import from_dict
    from xr1_policy_node.runtime.config import config_changes

    # --set as the tests and docs write it, and a YAML true in a params file
    assert config_changes(NodeConfig(), ["cameras_in_worker=true", "executor_priority=10"]) == {
        "cameras_in_worker": "true", "executor_priority": 10}
    assert from_dict(NodeConfig, {"cameras_in_worker": True}).cameras_in_worker == "true"

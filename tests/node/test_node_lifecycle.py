"""The policy node as a managed (lifecycle) node, driven through its real lifecycle services."""

from __future__ import annotations

import time

import pytest
from node_helpers import bridge_args, node_args, publish_cli, wait_until

pytestmark = pytest.mark.slow
NODE = "/xr1_policy_node"


def _transition(probe, label: str) -> bool:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    ids = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
           "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP}
    client = probe.node.create_client(ChangeState, f"{NODE}/change_state")
    try:
        assert client.wait_for_service(timeout_sec=60)
        fut = client.call_async(ChangeState.Request(transition=Transition(id=ids[label])))
        wait_until(fut.done, 60, f"{label} answered")
        return fut.result().success
    finally:
        probe.node.destroy_client(client)


def _state(probe) -> str:
    from lifecycle_msgs.srv import GetState

    client = probe.node.create_client(GetState, f"{NODE}/get_state")
    try:
        assert client.wait_for_service(timeout_sec=60)
        fut = client.call_async(GetState.Request())
        wait_until(fut.done, 30, "get_state answered")
        return fut.result().current_state.label
    finally:
        probe.node.destroy_client(client)


def _quiet(probe, seconds: float) -> list:
    t0 = time.monotonic()
    time.sleep(seconds)
    return probe.commands_since(t0)


def test_lifecycle_transitions_gate_the_commands(procs, probe):
    procs("bridge", bridge_args())
    node = procs("node", node_args("--set", "scripted_policy=wave", "--set", "autostart=false"))
    assert _state(probe) == "unconfigured"
    assert _quiet(probe, 1.0) == [] and probe.last_status() is None
    assert not _transition(probe, "activate")  # refused: not configured yet
    assert _state(probe) == "unconfigured"

    assert _transition(probe, "configure") and _state(probe) == "inactive"
    probe.wait_status(lambda s: True, 30, "status once configured")
    assert _quiet(probe, 1.0) == []  # configured, not active: nothing commanded

    assert _transition(probe, "activate") and _state(probe) == "active"
    wait_until(lambda: len(probe.commands_since(time.monotonic() - 1.0)) > 20, 60, "commands")
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'wave'}")
    probe.wait_status(lambda s: s.mode_name == "RUNNING", 60, "running")

    t0 = time.monotonic()
    assert _transition(probe, "deactivate") and _state(probe) == "inactive"
    time.sleep(0.5)
    held = probe.commands_since(t0)
    assert len(held) <= 3, len(held)  # the ticks in flight, then one hold command
    assert _quiet(probe, 1.5) == []  # and nothing more
    assert _transition(probe, "activate")  # activate again: the commands come back
    wait_until(lambda: len(probe.commands_since(time.monotonic() - 1.0)) > 20, 60, "commands again")
    assert _transition(probe, "deactivate") and _transition(probe, "cleanup")
    assert _state(probe) == "unconfigured"
    assert node.alive()

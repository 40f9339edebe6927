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
    request = ChangeState.Request(transition=Transition(id=ids[label]))
    return probe.call(ChangeState, f"{NODE}/change_state", request, timeout=60).success


def _state(probe) -> str:
    from lifecycle_msgs.srv import GetState

    return probe.call(GetState, f"{NODE}/get_state", GetState.Request(), timeout=60,
                      answer_timeout=30).current_state.label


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
    # DEGRADED: running with late chunks, as a loaded machine makes them.
    probe.wait_status(lambda s: s.mode_name in ("RUNNING", "DEGRADED"), 60, "running")

    assert _transition(probe, "deactivate")
    t0 = time.monotonic()  # the node answers after it stopped ticking and sent its hold
    assert _state(probe) == "inactive"
    time.sleep(0.5)
    held = probe.commands_since(t0)
    assert len(held) <= 3, len(held)  # the ones still in delivery, the hold command
    assert _quiet(probe, 1.5) == []  # and nothing more
    assert _transition(probe, "activate")  # activate again: the commands come back
    wait_until(lambda: len(probe.commands_since(time.monotonic() - 1.0)) > 20, 60, "commands again")
    assert _transition(probe, "deactivate") and _transition(probe, "cleanup")
    assert _state(probe) == "unconfigured"
    assert node.alive()

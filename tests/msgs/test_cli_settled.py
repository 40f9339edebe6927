"""cli_common.settled, the graph poll every CLI verb waits on, without a ROS graph: a probe
that steps through the values discovery would show."""

from __future__ import annotations

import time

from xr1_msgs_py.cli_common import settled


def stepping(values: list, every: float):
    """A probe that gives values[k] after k * every seconds (the last one from then on)."""
    start = time.monotonic()
    return lambda: values[min(int((time.monotonic() - start) / every), len(values) - 1)]


def test_waits_for_a_value_that_stays_and_for_one_that_is_complete():
    # One endpoint, then two: the first sighting is not returned.
    assert settled(stepping([None, 1, 2], every=0.2), timeout=10, settle=0.5) == 2
    # The endpoint first named _NODE_NAME_UNKNOWN_, then its node: the named one comes back
    # although the unnamed one stayed the same for longer than `settle`.
    probe = stepping([None, "_NODE_NAME_UNKNOWN_", "peer"], every=0.8)
    assert settled(probe, timeout=10, settle=0.3,
                   complete=lambda v: v != "_NODE_NAME_UNKNOWN_") == "peer"


def test_gives_the_last_value_when_the_time_runs_out():
    start = time.monotonic()
    assert settled(lambda: "_NODE_NAME_UNKNOWN_", timeout=0.5, settle=0.1,
                   complete=lambda v: False) == "_NODE_NAME_UNKNOWN_"
    assert settled(lambda: None, timeout=0.3) is None
    assert time.monotonic() - start < 5

"""The bridge's pacer: sim time against wall time, and what it does after a stall."""

from __future__ import annotations

import time

from sim_bridge.pacing import Pacer


def test_after_a_stall_the_pacer_reanchors_instead_of_racing():
    dt = 0.01
    pacer = Pacer(speed=1.0)
    pacer.wait(0.0)  # anchors
    pacer.wait(dt)
    time.sleep(0.2)  # a slow step: 0.2 s behind, far past max_lag
    pacer.wait(2 * dt)  # late: re-anchors, no sleep
    assert pacer.overruns == 1
    t = time.monotonic()
    pacer.wait(3 * dt)  # paced again from the new anchor: sleeps a period, does not race
    assert time.monotonic() - t >= 0.5 * dt


def test_a_small_lag_is_made_up():
    pacer = Pacer(speed=1.0, max_lag=0.5)
    pacer.wait(0.0)
    time.sleep(0.05)
    pacer.wait(0.01)  # 40 ms behind, under max_lag: caught up, not re-anchored
    assert pacer.overruns == 0


def test_speed_zero_never_sleeps():
    pacer = Pacer(speed=0.0)
    t = time.monotonic()
    for i in range(100):
        pacer.wait(i * 1.0)
    assert time.monotonic() - t < 5.0  # 100 sim seconds

"""The wall-clock control thread: ticks on a fixed grid, survives a bad tick, skips (never
bursts) after an overrun, and no tick runs after stop() returns."""

import os
import threading
import time

import pytest

from xr1_policy_node.runtime.control_thread import ControlThread


def _collect(period: float, tick_extra=None, priority: int = 0):
    times: list[float] = []
    errors: list[BaseException] = []
    lock = threading.Lock()

    def tick() -> None:
        with lock:
            times.append(time.monotonic())
        if tick_extra is not None:
            tick_extra(len(times))

    return ControlThread(period, tick, errors.append, priority), times, errors


def test_ticks_at_the_period_and_stop_is_final():
    loop, times, errors = _collect(0.01)
    loop.start()
    time.sleep(0.5)
    loop.stop()
    n = len(times)
    time.sleep(0.05)
    assert len(times) == n, "a tick ran after stop() returned"
    assert not errors
    # Deadlines are k * period from the start: the count cannot drift above the grid, and
    # even on a loaded machine most of the 50 deadlines are met.
    assert 25 <= n <= 51


def test_a_failing_tick_is_reported_and_the_loop_goes_on():
    def fail_third(k: int) -> None:
        if k == 3:
            raise RuntimeError("boom")

    loop, times, errors = _collect(0.01, fail_third)
    loop.start()
    time.sleep(0.3)
    loop.stop()
    assert len(errors) == 1 and "boom" in str(errors[0])
    assert len(times) > 5


def test_an_overrun_skips_the_missed_deadlines_instead_of_bursting():
    def slow_fifth(k: int) -> None:
        if k == 5:
            time.sleep(0.1)  # ten periods

    loop, times, _ = _collect(0.01, slow_fifth)
    loop.start()
    time.sleep(0.4)
    loop.stop()
    gaps = [b - a for a, b in zip(times[5:], times[6:], strict=False)]
    assert loop.skipped >= 8
    # After the overrun: one immediate catch-up tick, then the grid again; no run of
    # back-to-back ticks making up the missed ones.
    assert sum(g < 0.002 for g in gaps) <= 1


def test_rejects_a_nonpositive_period():
    with pytest.raises(ValueError):
        ControlThread(0.0, lambda: None, lambda e: None)


def test_asks_for_sched_fifo_and_reports_what_it_got():
    loop, times, _ = _collect(0.01, priority=10)
    loop.start()
    try:
        policy = None
        if loop.realtime:  # the policy must be the thread's own, seen from inside the tick
            wait_end = time.monotonic() + 1.0
            while not times and time.monotonic() < wait_end:
                time.sleep(0.01)
            policy = os.sched_getscheduler(loop._thread.native_id)
    finally:
        loop.stop()
    # Either SCHED_FIFO was granted to the control thread, and to it alone, or the refusal
    # says why; never silently neither.
    if loop.realtime:
        assert policy == os.SCHED_FIFO and not loop.priority_error
        assert os.sched_getscheduler(0) == os.SCHED_OTHER, "the caller's thread changed too"
    else:
        assert "SCHED_FIFO 10 refused" in loop.priority_error


def test_normal_priority_asks_for_nothing():
    loop, _, _ = _collect(0.01)
    loop.start()
    loop.stop()
    assert not loop.realtime and not loop.priority_error


def test_rejects_a_priority_outside_the_fifo_range():
    with pytest.raises(ValueError, match="0..99"):
        ControlThread(0.01, lambda: None, lambda e: None, priority=100)


def test_wake_lateness_and_tick_time_are_measured_apart():
    def slow_every_tick(_k: int) -> None:
        time.sleep(0.003)  # the tick's own work

    loop, times, _ = _collect(0.01, slow_every_tick)
    loop.start()
    time.sleep(0.3)
    loop.stop()
    n = len(times)
    assert loop.tick_time.count == n and loop.wake_late.count == n
    # every tick took its 3 ms; a wake-up is not before its deadline (1 ms for rounding)
    assert loop.tick_time.percentile(0) >= 0.003
    assert loop.wake_late.percentile(0) >= -0.001
    # the wake-up is measured from the deadline, not from the end of the last tick
    assert loop.wake_late.percentile(50) < loop.tick_time.percentile(50) + 0.005

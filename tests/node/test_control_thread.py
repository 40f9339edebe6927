"""The wall-clock control thread: ticks on a fixed grid, survives a bad tick, skips (never
bursts) after an overrun, and no tick runs after stop() returns."""

import threading
import time

import pytest

from xr1_policy_node.runtime.control_thread import ControlThread


def _collect(period: float, tick_extra=None):
    times: list[float] = []
    errors: list[BaseException] = []
    lock = threading.Lock()

    def tick() -> None:
        with lock:
            times.append(time.monotonic())
        if tick_extra is not None:
            tick_extra(len(times))

    return ControlThread(period, tick, errors.append), times, errors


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

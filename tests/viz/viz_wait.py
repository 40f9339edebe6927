"""Waiting on a condition in the viz tests."""

from __future__ import annotations

import time


def wait_until(pred, timeout: float, what: str, period: float = 0.05):
    """pred()'s first truthy value within `timeout` s; else an AssertionError naming `what`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if v := pred():
            return v
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")

"""Waiting for DDS discovery: a message published before a subscriber has matched is lost.

Discovery is per endpoint pair, so hearing a node on one topic says nothing about whether it
has matched this publisher yet. Every tool that publishes something that must arrive (a bag's
first messages, a reset, a recorded frame) waits here first.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence


def wait_for_subscribers(publishers: Sequence, timeout_s: float, minimum: int = 1,
                         wait: Callable[[], None] | None = None,
                         ok: Callable[[], bool] = lambda: True) -> list[str]:
    """Wait until each publisher has at least `minimum` matched subscriptions, `timeout_s`
    passes, or `ok()` turns False. `wait` is called between checks (default: sleep 20 ms; pass
    an executor's spin_once where callbacks must run meanwhile).

    Returns the topics still short of `minimum` (empty: all matched); what to do about them
    (raise, warn, go on) is the caller's.
    """
    wait = wait or (lambda: time.sleep(0.02))
    deadline = time.monotonic() + timeout_s

    def short() -> list[str]:
        return [p.topic_name for p in publishers if p.get_subscription_count() < minimum]

    missing = short()
    while missing and ok() and time.monotonic() < deadline:
        wait()
        missing = short()
    return missing

"""Receive-rate statistics of a topic (the logic of `ros2 topic hz`, without rclpy).

The CLI feeds `TopicHz.record` from a subscription callback with a clock reading in
nanoseconds; tests feed it synthetic times.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

DEFAULT_WINDOW_SIZE = 10000


@dataclass(frozen=True)
class HzStats:
    """Rate over the last `window` inter-arrival intervals; deltas in seconds."""

    rate: float
    min_delta: float
    max_delta: float
    std_dev: float
    window: int

    def format(self) -> str:
        return (f"average rate: {self.rate:.3f}\n\tmin: {self.min_delta:.3f}s max: "
                f"{self.max_delta:.3f}s std dev: {self.std_dev:.5f}s window: {self.window}")


class TopicHz:
    """Inter-arrival intervals of the last `window_size` messages."""

    def __init__(self, window_size: int = DEFAULT_WINDOW_SIZE) -> None:
        if window_size < 1:
            raise ValueError(f"window_size must be a positive integer, got {window_size}")
        self._deltas: deque[int] = deque(maxlen=window_size)
        self._last_ns: int | None = None
        self.count = 0

    def record(self, now_ns: int) -> None:
        """One message arrived at `now_ns` (any monotonic clock, nanoseconds)."""
        if self._last_ns is not None and now_ns < self._last_ns:
            # Clock went backwards (e.g. sim time reset): start over, like ros2cli.
            self._deltas.clear()
        elif self._last_ns is not None:
            self._deltas.append(now_ns - self._last_ns)
        self._last_ns = now_ns
        self.count += 1

    def stats(self) -> HzStats | None:
        """Statistics of the window, or None before two messages have arrived."""
        n = len(self._deltas)
        if n == 0:
            return None
        mean = sum(self._deltas) / n
        std = math.sqrt(sum((d - mean) ** 2 for d in self._deltas) / n)
        return HzStats(
            rate=1e9 / mean if mean > 0 else 0.0,
            min_delta=min(self._deltas) * 1e-9,
            max_delta=max(self._deltas) * 1e-9,
            std_dev=std * 1e-9,
            window=n,
        )

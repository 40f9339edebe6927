"""Bandwidth of a topic (the logic of `ros2 topic bw`, without rclpy).

The CLI feeds `TopicBandwidth.record` from a raw subscription with the serialized size and a
monotonic clock reading; tests feed it synthetic values. As in ros2cli, the rate is the bytes
of the last `window` messages over the time from the first of them to now.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

DEFAULT_WINDOW_SIZE = 100  # ros2cli's default


def _size(value: float, unit: int, name: str) -> str:
    return f"{value:.0f} B" if unit == 1 else f"{value / unit:.2f} {name}"


@dataclass(frozen=True)
class BwStats:
    bytes_per_s: float
    count: int
    mean: float
    min_size: int
    max_size: int

    def format(self) -> str:
        """ros2cli's two lines; one unit for all numbers, chosen by the rate."""
        unit, name = ((1, "B") if self.bytes_per_s < 1000 else (1000, "KB")
                      if self.bytes_per_s < 1_000_000 else (1_000_000, "MB"))
        bw, mean, lo, hi = (_size(v, unit, name) for v in
                            (self.bytes_per_s, self.mean, self.min_size, self.max_size))
        return f"{bw}/s from {self.count} messages\n\tMessage size mean: {mean} min: {lo} max: {hi}"


class TopicBandwidth:
    """Sizes and arrival times of the last `window_size` messages."""

    def __init__(self, window_size: int = DEFAULT_WINDOW_SIZE) -> None:
        if window_size < 1:
            raise ValueError(f"window_size must be a positive integer, got {window_size}")
        self._samples: deque[tuple[float, int]] = deque(maxlen=window_size)
        self.count = 0

    def record(self, now_s: float, size: int) -> None:
        """One message of `size` bytes arrived at `now_s` (monotonic seconds)."""
        self._samples.append((now_s, size))
        self.count += 1

    def stats(self, now_s: float) -> BwStats | None:
        """Bandwidth up to `now_s`, or None before two messages have arrived."""
        if len(self._samples) < 2 or now_s <= self._samples[0][0]:
            return None
        sizes = [s for _, s in self._samples]
        total = sum(sizes)
        return BwStats(bytes_per_s=total / (now_s - self._samples[0][0]), count=len(sizes),
                       mean=total / len(sizes), min_size=min(sizes), max_size=max(sizes))

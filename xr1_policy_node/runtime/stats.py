"""Rolling latency percentiles and counters for status and diagnostics."""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class LatencyWindow:
    """The last ``size`` samples of one latency [s]; percentiles are NaN before the first."""

    def __init__(self, size: int) -> None:
        self._samples: deque[float] = deque(maxlen=size)
        self.count = 0

    def add(self, seconds: float) -> None:
        if math.isfinite(seconds):
            self._samples.append(float(seconds))
            self.count += 1

    def percentile(self, q: float) -> float:
        if not self._samples:
            return float("nan")
        return float(np.percentile(np.fromiter(self._samples, dtype=np.float64), q))

    def recent_max(self, n: int) -> float:
        """Largest of the last n samples (NaN if none): a cautious latency estimate."""
        if not self._samples:
            return float("nan")
        tail = list(self._samples)[-n:]
        return max(tail)

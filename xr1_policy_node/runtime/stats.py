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


# Where a chunk's time goes, from the oldest camera frame of its observation to the first
# command that uses it (their sum is the end-to-end latency):
STAGES = (
    "transport",  # camera stamp -> the frame reached the node (render, DDS); in the executor
    # role: the chunk's DDS hop (taken by the inference node -> received here)
    "frame_wait",  # reached the node -> the observation was formed and sent (trigger wait)
    "worker",  # preprocess + inference + IK inside the worker
    "pipe",  # sent -> result taken, less the worker's time (IPC, the poll at the next tick)
    "to_command",  # result taken -> the first command moving toward one of its actions
)


class LatencyTrace:
    """One LatencyWindow per stage of STAGES."""

    def __init__(self, size: int) -> None:
        self._windows = {stage: LatencyWindow(size) for stage in STAGES}

    def add(self, stage: str, seconds: float) -> None:
        self._windows[stage].add(seconds)

    def percentiles(self) -> dict[str, tuple[float, float]]:
        """stage -> (p50, p99) in seconds, NaN before the first sample."""
        return {s: (w.percentile(50), w.percentile(99)) for s, w in self._windows.items()}

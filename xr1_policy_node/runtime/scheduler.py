"""Chunk scheduling: a chunk clock, timestamp alignment of arriving chunks, and splicing.

Timeline convention: action i of a chunk is *commanded* at chunk time i * step_dt after the
chunk's stamp (the observation it came from) and reached one step later (ruckig's minimum
duration is one step). The chunk clock runs at ``scale`` (1.0 = real time; < 1 when degraded,
0 when frozen), so alignment uses chunk-clock time, not wall time: an arriving chunk starts at
index floor((C(now) - C(stamp)) / step_dt) and the actions before it are dropped as expired.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque
from dataclasses import dataclass

import numpy as np

from xr1_policy_node.runtime.chunk import Chunk


@dataclass(frozen=True)
class Waypoint:
    index: int
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    base_twist: np.ndarray
    min_duration: float
    final: bool  # last action of the chunk: comes to rest


class ChunkClock:
    """Integrates the chunk-clock scale over node time; answers C(t) for recent t."""

    def __init__(self, history_s: float = 30.0) -> None:
        self._t: deque[float] = deque()
        self._c: deque[float] = deque()
        self._history = history_s
        self.scale = 1.0

    def advance(self, now: float, limit: float | None = None) -> float:
        """C(now); with `limit`, the clock stops there (it never runs backwards)."""
        if self._t:
            dt = now - self._t[-1]
            if dt <= 0:
                return self._c[-1]
            c = self._c[-1] + self.scale * dt
            if limit is not None and c > limit:
                c = max(limit, self._c[-1])
        else:
            c = 0.0
        self._t.append(now)
        self._c.append(c)
        while self._t and self._t[0] < now - self._history:
            self._t.popleft()
            self._c.popleft()
        return c

    def value(self) -> float:
        return self._c[-1] if self._c else 0.0

    def at(self, t: float) -> float:
        """C(t), interpolated; beyond the history it extrapolates at scale 1 (conservative)."""
        if not self._t:
            return 0.0
        if t >= self._t[-1]:
            return self._c[-1]
        if t <= self._t[0]:
            return self._c[0] - (self._t[0] - t)
        i = bisect_right(self._t, t)
        t0, t1, c0, c1 = self._t[i - 1], self._t[i], self._c[i - 1], self._c[i]
        return c0 + (c1 - c0) * (t - t0) / (t1 - t0)

    def reset(self) -> None:
        self._t.clear()
        self._c.clear()


class ChunkScheduler:
    """Holds the chunk being executed and yields a new waypoint whenever its index advances."""

    def __init__(self) -> None:
        self.clock = ChunkClock()
        self.chunk: Chunk | None = None
        self._origin = 0.0  # chunk clock value at the chunk's stamp
        self._index = -1  # last index handed out
        # Chunk-clock limit while a request is in flight: never run past its committed prefix.
        self.freeze_at: float | None = None
        self.chunks_accepted = 0
        self.chunks_dropped = 0
        self.actions_dropped = 0

    def freeze(self, at: float) -> None:
        """Never run the chunk clock past `at` (the end of the prefix a request committed)."""
        self.freeze_at = at

    def unfreeze(self) -> None:
        self.freeze_at = None

    def set_clock_scale(self, scale: float) -> None:
        """1.0: real time; < 1 slows the chunk clock (degraded: chunks arrive late)."""
        self.clock.scale = scale

    def due_index(self, chunk: Chunk) -> int:
        """The index `chunk` would start at if accepted now."""
        elapsed = self.clock.value() - self.clock.at(chunk.stamp)
        return max(0, int(math.floor(max(0.0, elapsed) / chunk.step_dt + 1e-9)))

    def complete_plan(self, chunk_id: int, positions: np.ndarray, clamps: int) -> bool:
        """The rest of the current chunk's joint plan arrived; False if that chunk is gone."""
        if self.chunk is None or self.chunk.chunk_id != chunk_id:
            return False
        self.chunk = self.chunk.with_rest(positions, clamps)
        return True

    def count_dropped(self, chunks: int = 1) -> None:
        """Chunks that never reached the scheduler (another episode, a fault, e-stop)."""
        self.chunks_dropped += chunks

    def tick(self, now: float) -> None:
        # Do not execute uncommitted actions: a request in flight freezes the clock at the end
        # of the prefix it committed.
        self.clock.advance(now, self.freeze_at)

    def elapsed(self) -> float:
        """Chunk-clock seconds since the current chunk's stamp."""
        return self.clock.value() - self._origin

    def index(self) -> int:
        if self.chunk is None:
            return -1
        return int(math.floor(self.elapsed() / self.chunk.step_dt + 1e-9))

    def remaining(self) -> int:
        """Actions of the current chunk not yet commanded (0 when none)."""
        if self.chunk is None:
            return 0
        return max(0, self.chunk.horizon - 1 - self.index())

    def frozen(self) -> bool:
        return self.freeze_at is not None and self.clock.value() >= self.freeze_at - 1e-9

    def accept(self, chunk: Chunk, now: float) -> bool:
        """Splice in a new chunk aligned by its stamp; False (and counted) if fully expired."""
        start = self.due_index(chunk)
        if start >= chunk.horizon:
            self.chunks_dropped += 1
            self.actions_dropped += chunk.horizon
            return False
        self.actions_dropped += start
        self.chunk = chunk
        self._origin = self.clock.at(chunk.stamp)
        self._index = start - 1
        self.chunks_accepted += 1
        return True

    def drop(self) -> None:
        """Forget the current chunk (new episode, pause, fault)."""
        self.chunk = None
        self._index = -1
        self.freeze_at = None

    def committed(self, stamp: float, max_steps: int) -> tuple[np.ndarray, np.ndarray, int, float]:
        """Actions of the current chunk committed from ``stamp`` on (at most max_steps).

        Returns (actions (P, D), their reference_q, index of the first, chunk-clock value at the
        end of the prefix, where the clock must freeze until the next chunk arrives).
        """
        ch = self.chunk
        assert ch is not None
        first = int(math.floor(max(0.0, self.clock.at(stamp) - self._origin) / ch.step_dt
                               + 1e-9))
        first = min(first, ch.horizon - 1)
        last = min(ch.horizon, first + max_steps)
        # Just before action `last` would be commanded: the index stays at last - 1.
        end = self._origin + last * ch.step_dt - 1e-6
        return ch.actions[first:last], ch.reference_q, first, end

    def stop_waypoint(self) -> Waypoint | None:
        """The current action as a waypoint to come to rest at (clock frozen or paused)."""
        ch = self.chunk
        if ch is None or self._index < 0:
            return None
        i = self._index
        z = np.zeros_like(ch.positions[i])
        return Waypoint(index=i, position=ch.positions[i], velocity=z, acceleration=z,
                        base_twist=np.zeros(3), min_duration=ch.step_dt, final=True)

    def next_waypoint(self) -> Waypoint | None:
        """The waypoint to give the smoother if the chunk index advanced since the last call."""
        ch = self.chunk
        if ch is None:
            return None
        # Not past the planned steps (the rest of a plan may still be on its way: the motion
        # then comes to rest at the last planned one and resumes when the rest arrives).
        last = min(ch.horizon, ch.planned_steps) - 1
        i = min(self.index(), last)
        if i <= self._index:
            return None
        self._index = i
        dt = ch.step_dt / max(self.clock.scale, 1e-6)
        p = ch.positions
        final = i == last
        if final or self.frozen():
            vel = np.zeros_like(p[i])
            acc = np.zeros_like(p[i])
        else:
            prev = p[i - 1] if i > 0 else p[i]
            vel = (p[i + 1] - prev) / (2 * dt) if i > 0 else (p[i + 1] - p[i]) / dt
            acc = (p[i + 1] - 2 * p[i] + prev) / (dt * dt) if i > 0 else np.zeros_like(p[i])
        return Waypoint(index=i, position=p[i], velocity=vel, acceleration=acc,
                        base_twist=ch.base_twist[i], min_duration=dt, final=final)

    def reset(self) -> None:
        self.drop()
        self.clock.reset()

"""ChunkIntake (executor role): chunks from /xr1/action_chunk -> IK in the worker -> Chunk.

Only the newest chunk waits for the solver (an older one still waiting is superseded); chunks
of another action layout or computed before the current instruction are dropped.
"""

from __future__ import annotations

import math
from dataclasses import replace

from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.inference_loop import Taken
from xr1_policy_node.runtime.jobs import JobResult, SolveRequest
from xr1_policy_node.runtime.requests import RequestTracker
from xr1_policy_node.runtime.stats import LatencyWindow


class ChunkIntake:
    def __init__(self, requests: RequestTracker, layout_version: str, action_dim: int,
                 latency_window: int = 200) -> None:
        self.requests = requests
        self.layout_version = layout_version
        self.action_dim = action_dim
        self.lat_obs_chunk = LatencyWindow(latency_window)  # chunk stamp -> solved here
        self.scale = 1.0  # the chunk clock runs at the inference node's pace
        self.over_budget = False  # the inference node judges its own latency
        self.received = 0
        self.dropped = 0  # chunks that never reached the scheduler
        self._pending: Chunk | None = None
        self._last_id: int | None = None

    def offer(self, chunk: Chunk, episode_start: float, now: float) -> str:
        """Queue a received chunk for solving; returns why it was refused ("" if queued)."""
        self.received += 1
        if math.isnan(chunk.image_stamp):
            # The message carries one stamp, the observation's: end to end starts there.
            chunk = replace(chunk, image_stamp=chunk.stamp)
        if math.isfinite(chunk.inference_latency):
            # The DDS hop: the inference node took its answer at stamp + inference_latency
            # and published it from the same tick (one clock: same machine or synchronised).
            hop = now - (chunk.stamp + chunk.inference_latency)
            chunk = replace(chunk, trace={"transport": hop})
        if chunk.layout_version != self.layout_version or chunk.actions.shape[1] != self.action_dim:
            self.dropped += 1
            return (f"layout {chunk.layout_version!r} / dim {chunk.actions.shape[1]} does not "
                    f"match {self.layout_version!r} / {self.action_dim}")
        if chunk.stamp < episode_start:
            self.dropped += 1  # computed before the current instruction
            return ""
        if self._last_id is not None and chunk.chunk_id > self._last_id + 1:
            self.dropped += chunk.chunk_id - self._last_id - 1  # lost on the way
        self._last_id = chunk.chunk_id
        if self._pending is not None:
            self.dropped += 1  # superseded before it could be solved
        self._pending = chunk
        return ""

    def due(self) -> bool:
        return self._pending is not None and self.requests.can_submit()

    def trigger(self, buffer, scheduler, episode, warm_q, now: float) -> None:
        """The InferenceLoop's call: solve the waiting chunk when the worker is free (the
        observation and the chunk timing are the inference node's)."""
        if self.due():
            self.request(warm_q, now)

    def request(self, warm_q, now: float) -> bool:
        ch, self._pending = self._pending, None
        req = SolveRequest(self.requests.new_id(), ch.episode_id, ch.stamp, ch.actions,
                           ch.reference_q, warm_q)
        return self.requests.submit(req, ch.episode_id, ch.image_stamp, now, chunk=ch)

    def take(self, res: JobResult | None, now: float, episode_id: int = 0) -> Taken:
        """``episode_id``: the InferenceLoop's signature; chunks of an earlier episode were
        refused by offer()."""
        done = self.requests.answer(res)
        if done is None:
            return Taken()
        if res.error:
            return Taken(error=res.error, detail=res.detail)
        worker = res.timings.get("ik", 0.0)
        planned = replace(done.chunk.with_plan(res.positions, res.base_twist, res.clamps),
                          trace={**done.chunk.trace, "worker": worker,
                                 "pipe": now - done.sent_at - worker},
                          taken_at=now)
        self.lat_obs_chunk.add(now - planned.stamp)
        return Taken(chunk=planned)

    def forget(self) -> None:
        """A new instruction, a clock jump: the waiting chunk is void."""
        self._pending = None

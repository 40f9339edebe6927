"""InferenceLoop (combined and inference roles): snapshot -> committed prefix -> request ->
result -> Chunk, with the latency estimate that sizes the prefix and degrades the chunk clock.

XR-0 style: a new chunk is requested once the current one has fewer than trigger_remaining
actions left; the actions the robot will execute while the request is in flight (the
committed prefix, sized by the recent latency) go with it, and the chunk clock may not run past
them until the answer arrives.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.episode import Episode
from xr1_policy_node.runtime.jobs import InferRequest, JobResult
from xr1_policy_node.runtime.observation import ObservationBuffer, Snapshot
from xr1_policy_node.runtime.requests import RequestTracker
from xr1_policy_node.runtime.scheduler import ChunkScheduler
from xr1_policy_node.runtime.stats import LatencyWindow


class Taken(NamedTuple):
    """What an answer of the worker brought: a chunk (its plan possibly partial), the rest of
    a chunk's plan, a fault, or nothing usable."""

    chunk: Chunk | None = None
    error: str = ""  # a model fault code
    detail: str = ""
    dropped: bool = False  # a good answer for an episode that is over
    rest: JobResult | None = None  # rows first_row.. of the plan of chunk `rest_of`
    rest_of: int = 0


class InferenceLoop:
    def __init__(self, cfg: NodeConfig, requests: RequestTracker, solve_ik: bool,
                 layout_version: str = "1") -> None:
        self.cfg = cfg
        self.layout_version = layout_version  # of the robot's action layout: chunks carry it
        self.requests = requests
        self.solve_ik = solve_ik  # the inference role leaves IK to its executor
        w = cfg.latency_window
        self.lat_pre, self.lat_inf, self.lat_obs_chunk = (LatencyWindow(w), LatencyWindow(w),
                                                          LatencyWindow(w))
        self.scale = 1.0  # chunk clock scale (< 1: degraded, slowed down)
        self.over_budget = False  # the recent latency exceeds what the prefix covers
        self.received = 0  # results received (chunks_received of the status)
        self.dropped = 0  # the loop hands every chunk on (the scheduler counts its drops)
        self._seq = 0
        self._partial = 0  # id of the chunk whose plan is still incomplete

    def prefix_budget(self) -> int:
        """The config's prefix budget, capped by what the checkpoint was trained with."""
        trained = self.requests.supervisor.policy_info().get("max_prefix")
        return min(self.cfg.max_prefix_steps, trained or self.cfg.max_prefix_steps)

    def due(self, scheduler: ChunkScheduler) -> bool:
        """A request may go now: none in flight, and the chunk running out (or none)."""
        if not self.requests.can_submit():
            return False
        return (scheduler.chunk is None
                or scheduler.remaining() < self.cfg.trigger_remaining)

    def trigger(self, buffer: ObservationBuffer, scheduler: ChunkScheduler, episode: Episode,
                warm_q, now: float) -> None:
        """Request a chunk if one is due and the inputs make an observation; IK starts from
        ``warm_q`` (None: from the measured state)."""
        if self.due(scheduler) and (snap := buffer.snapshot(now)) is not None:
            self.request(snap, scheduler, episode.id, episode.instruction,
                         snap.q if warm_q is None else warm_q, now)

    def request(self, snap: Snapshot, scheduler: ChunkScheduler, episode_id: int,
                instruction: str, warm_q, now: float) -> bool:
        """Send the request for `snap`; freezes the chunk clock at the end of its prefix."""
        chunk = scheduler.chunk
        prefix = prefix_ref = freeze = None
        steps = 0 if chunk is None else self._prefix_steps(chunk.step_dt)
        if steps > 0:
            prefix, prefix_ref, _, freeze = scheduler.committed(snap.stamp, steps)
        req = InferRequest(self.requests.new_id(), episode_id, snap.stamp, snap.q, snap.images,
                           instruction, warm_q, prefix, prefix_ref, solve_ik=self.solve_ik,
                           plan_first=self._plan_first(), frames=snap.frames)
        oldest = min(snap.image_stamps, key=snap.image_stamps.get)
        if not self.requests.submit(req, episode_id, snap.image_stamps[oldest], now,
                                    image_received=snap.image_received[oldest]):
            return False
        if freeze is not None:
            scheduler.freeze(freeze)
        return True

    def take(self, res: JobResult | None, now: float, episode_id: int) -> Taken:
        done = self.requests.answer(res)
        if done is None:
            return Taken()  # nothing, or the answer to an abandoned request
        if res.first_row > 0:  # the rest of the last chunk's plan
            partial, self._partial = self._partial, 0
            if not partial:
                return Taken()  # its first part was dropped
            if res.error:
                return Taken(error=res.error, detail=res.detail)
            return Taken(rest=res, rest_of=partial)
        self.received += 1
        if res.error:
            return Taken(error=res.error, detail=res.detail)
        if "preprocess" in res.timings:
            self.lat_pre.add(res.timings["preprocess"])
        if "inference" in res.timings:
            self.lat_inf.add(res.timings["inference"])
        if done.episode_id != episode_id:
            return Taken(dropped=True)
        latency = now - res.stamp
        self.lat_obs_chunk.add(latency)
        self._update_degradation()
        self._seq += 1
        chunk = Chunk(chunk_id=self._seq, episode_id=done.episode_id, stamp=res.stamp,
                      step_dt=self.cfg.action_dt, actions=res.actions, reference_q=res.reference_q,
                      prefix_length=res.prefix_length, source=self.requests.supervisor.source,
                      inference_latency=latency, layout_version=self.layout_version,
                      image_stamp=done.image_stamp,
                      trace=request_trace(done, res, now), taken_at=now)
        if res.positions is not None:
            chunk = chunk.with_plan(res.positions, res.base_twist, res.clamps)
            self._partial = 0 if res.complete else chunk.chunk_id
        return Taken(chunk=chunk)

    def forget(self) -> None:
        """A clock jump: the rest of an incomplete plan belongs to a dropped chunk."""
        self._partial = 0

    def _latency_steps(self, step_dt: float) -> int | None:
        """Chunk steps that pass while a request is in flight (the recent latency, on the chunk
        clock); None before the first answer."""
        est = self.lat_obs_chunk.recent_max(3)
        if not math.isfinite(est):
            return None
        return math.ceil(est * self.scale / step_dt - 1e-6)

    def _plan_first(self) -> int:
        """Steps of the plan to solve before answering: those due by the time the answer is
        expected, plus plan_ahead_steps; 0 (all) without an estimate or without IK."""
        steps = self._latency_steps(self.cfg.action_dt)
        if not self.solve_ik or self.cfg.plan_ahead_steps == 0 or steps is None:
            return 0
        return steps + self.cfg.plan_ahead_steps

    def _prefix_steps(self, step_dt: float) -> int:
        budget = self.prefix_budget()
        if budget == 0:
            return 0  # prefix conditioning off
        steps = self._latency_steps(step_dt)
        return budget if steps is None else max(1, min(budget, steps))

    def _update_degradation(self) -> None:
        est = self.lat_obs_chunk.recent_max(3)
        # Without a prefix the new chunk is due before the current one runs out.
        budget = (self.prefix_budget() or self.cfg.trigger_remaining) * self.cfg.action_dt
        self.over_budget = math.isfinite(est) and est > budget
        if self.over_budget and self.cfg.degrade_policy == "slow":
            self.scale = max(self.cfg.min_chunk_clock_scale, budget / est)
        else:
            self.scale = 1.0  # "hold": stop-and-go at the end of each committed prefix


WORKER_TIMINGS = ("preprocess", "inference", "ik")


def request_trace(done, res: JobResult, now: float) -> dict[str, float]:
    """The stages up to the result (runtime/stats.py STAGES) of the request `done` answered."""
    worker = sum(res.timings.get(k, 0.0) for k in WORKER_TIMINGS)
    return {"transport": done.image_received - done.image_stamp,
            "frame_wait": done.sent_at - done.image_received,
            "worker": worker, "pipe": now - done.sent_at - worker}

"""A synchronous worker on a given clock: the controller's tests (fake time) and the lock-step
evaluation (sim time) use it, so neither sleeps, races nor depends on machine load.

InlineWorker runs the real JobRunner (the real policy or a scripted one, real IK) inside
poll(): a request submitted at clock time t is answered by the first poll at or after
t + latency, however long the computation took in wall time. It also serves BatchRequests
(the fleet role's), with JobRunner.infer_batch.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from xr1_policy_node.runtime.camera_feed import FrameInfo, FrameStore
from xr1_policy_node.runtime.jobs import InferRequest, JobResult, JobRunner, PolicySpec
from xr1_policy_node.runtime.worker import READY, run_job


class InlineWorker:
    state = READY
    error = ""

    def __init__(self, spec: PolicySpec, clock: Callable[[], float], latency: float) -> None:
        self._runner = JobRunner(spec)
        self._runner.use_clock(clock)  # a scripted wave on fake time: repeatable runs
        self.source, self.info = self._runner.source, self._runner.info
        self._clock, self._latency = clock, latency
        self._job: tuple[object, float] | None = None  # (request, submitted at)
        self.submitted: list = []  # every request, for tests that inspect them

    @property
    def busy(self) -> bool:
        return self._job is not None

    def busy_for(self) -> float:
        return 0.0 if self._job is None else self._clock() - self._job[1]

    def can_submit(self) -> bool:
        return self._job is None

    def submit(self, req) -> bool:
        if self._job is not None:
            return False
        self._job = (req, self._clock())
        self.submitted.append(req)
        return True

    def poll(self) -> JobResult | None:
        if self._job is None or self.busy_for() < self._latency - 1e-9:
            return None
        req, started = self._job
        if req is None:  # the rest of a plan, one poll after its first part
            self._job = None
            return self._runner.finish()
        res = run_job(self._runner, req)
        self._job = None if getattr(res, "complete", True) else (None, started)
        return res

    def take_camera_events(self) -> list:
        return []  # images come with the requests

    def reseed(self, seed: int) -> None:
        self._runner.reseed(seed)

    def close(self, timeout: float = 0.0) -> None:
        self._job = None


class InlineFeedWorker(InlineWorker):
    """An InlineWorker that keeps the camera frames itself, as a process worker with
    cameras_in_worker does: `hear()` stands for its camera subscription; requests name frames
    by seq, and one naming a frame no longer kept is answered frame_lost."""

    def __init__(self, spec: PolicySpec, clock: Callable[[], float], latency: float,
                 keys: tuple[str, ...], shape: tuple[int, int]) -> None:
        super().__init__(spec, clock, latency)
        self.store = FrameStore(keys, (*shape, 3))
        self._events: list = []

    def hear(self, key: str, image: np.ndarray, stamp: float) -> int:
        seq = self.store.put(key, image)
        self._events.append(FrameInfo(key, seq, stamp, time.monotonic()))
        return seq

    def take_camera_events(self) -> list:
        out, self._events = self._events, []
        return out

    def poll(self) -> JobResult | None:
        if self._job is None or self.busy_for() < self._latency - 1e-9:
            return None
        req = self._job[0]
        if isinstance(req, InferRequest) and req.frames:
            views = self.store.images(req.frames)
            if views is None:
                self._job = None
                return JobResult(req.request_id, req.episode_id, req.stamp, error="frame_lost",
                                 detail=f"frames {req.frames} are no longer kept")
            self._job = (dataclasses.replace(req, images=views), self._job[1])
        return super().poll()

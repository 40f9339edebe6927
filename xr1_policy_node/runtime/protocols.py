"""The runtime's duck types, written down (checked by tests/runtime/test_protocols.py).

- ``Worker``: runs the JobRunner's jobs off the control path, one request at a time:
  worker.ProcessWorker, worker.ThreadWorker, inline_worker.InlineWorker (and InlineFeedWorker).
- ``WorkerHandle``: what a Controller (its RequestTracker, InferenceLoop, StatusReport) holds:
  a supervisor.WorkerSupervisor around one Worker, or a fleet robot's batch_worker.BatchPort.
- ``ChunkSource``: where a Controller's chunks come from: inference_loop.InferenceLoop (the
  policy) or chunk_intake.ChunkIntake (chunks from /xr1/action_chunk, the executor role).
  The policy's own timings (preprocess, inference) are the InferenceLoop's only: the status
  reports them as unknown for an intake.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from xr1_policy_node.runtime.inference_loop import Taken
from xr1_policy_node.runtime.jobs import BatchResult, JobResult
from xr1_policy_node.runtime.stats import LatencyWindow


@runtime_checkable
class Worker(Protocol):
    state: str  # worker.STARTING / READY / FAILED / DEAD
    error: str  # why it FAILED or is DEAD
    source: str  # what makes the chunks: checkpoint name, scripted:NAME, solver
    info: dict  # what the loaded policy says: {"horizon", "max_prefix", "action_rate_hz"}

    @property
    def busy(self) -> bool: ...
    def busy_for(self) -> float: ...
    def can_submit(self) -> bool: ...
    def submit(self, req) -> bool: ...
    def poll(self) -> JobResult | BatchResult | None: ...
    def take_camera_events(self) -> list: ...
    def close(self, timeout: float = ...) -> None: ...


@runtime_checkable
class WorkerHandle(Protocol):
    generation: int  # bumped when a worker is discarded: its requests are lost
    fault: str  # "", worker_dead, inference_timeout, checkpoint_load_failed, ...
    detail: str
    restarts: int

    @property
    def state(self) -> str: ...
    @property
    def source(self) -> str: ...
    @property
    def ready(self) -> bool: ...
    @property
    def busy(self) -> bool: ...
    def policy_info(self) -> dict: ...
    def can_submit(self) -> bool: ...
    def submit(self, req) -> bool: ...
    def poll(self) -> JobResult | None: ...
    def take_camera_events(self) -> list: ...
    def close(self) -> None: ...


@runtime_checkable
class ChunkSource(Protocol):
    received: int  # answers (chunks) received: chunks_received of the status
    dropped: int  # chunks that never reached the scheduler
    scale: float  # the chunk clock's scale (< 1: slowed down)
    over_budget: bool  # the recent latency exceeds what the prefix covers
    lat_obs_chunk: LatencyWindow  # observation stamp -> chunk ready here [s]

    def trigger(self, buffer, scheduler, episode, warm_q, now: float) -> None: ...
    def take(self, res: JobResult | None, now: float, episode_id: int) -> Taken: ...
    def forget(self) -> None: ...

"""Keeps one inference/solver worker alive: restarts a dead or hung one with a back-off."""

from __future__ import annotations

import time
from collections.abc import Callable

from xr1_policy_node.runtime.jobs import JobResult
from xr1_policy_node.runtime.protocols import Worker
from xr1_policy_node.runtime.worker import DEAD, FAILED, READY


class WorkerSupervisor:
    """Wraps a worker factory; ``poll`` never blocks and reports faults as codes."""

    def __init__(self, factory: Callable[[], Worker], inference_timeout_s: float,
                 start_timeout_s: float, restart_backoff_s: float = 1.0) -> None:
        self._factory = factory
        self._timeout = inference_timeout_s
        self._start_timeout = start_timeout_s
        self._backoff = restart_backoff_s
        self.restarts = 0
        self.generation = 0  # bumped whenever a worker is discarded: its requests are lost
        self.fault = ""  # "", "worker_dead", "inference_timeout", "checkpoint_load_failed", ...
        self.detail = ""
        self._dead_since: float | None = None
        self.worker: Worker | None = factory()
        self._started = time.monotonic()

    @property
    def ready(self) -> bool:
        return self.worker is not None and self.worker.state == READY

    @property
    def state(self) -> str:
        return self.worker.state if self.worker is not None else "restarting"

    @property
    def source(self) -> str:
        """What produces the chunks (checkpoint name, scripted:NAME, solver)."""
        return getattr(self.worker, "source", "") if self.worker is not None else ""

    def policy_info(self) -> dict:
        """What the loaded policy told us ({"horizon", "max_prefix"}; {} when unknown)."""
        return dict(self.worker.info) if self.worker is not None else {}

    def can_submit(self) -> bool:
        return self.worker is not None and self.worker.can_submit()

    @property
    def busy(self) -> bool:
        return self.worker is not None and self.worker.busy

    def submit(self, req) -> bool:
        return self.worker is not None and self.worker.submit(req)

    def poll(self) -> JobResult | None:
        w = self.worker
        if w is None:
            if self._dead_since is not None and time.monotonic() - self._dead_since > self._backoff:
                self._restart()
            return None
        res = w.poll()
        if w.state == FAILED:
            self.fault, self.detail = "checkpoint_load_failed", w.error
        elif w.state == DEAD:
            self.fault, self.detail = "worker_dead", w.error
            self._discard()
        elif w.busy and w.busy_for() > self._timeout:
            self.fault = "inference_timeout"
            self.detail = f"no result after {w.busy_for():.1f} s; restarting the worker"
            self._discard()
        elif w.state != READY and time.monotonic() - self._started > self._start_timeout:
            self.fault, self.detail = "worker_start_timeout", "worker did not become ready"
            self._discard()
        elif w.state == READY and self.fault in ("worker_dead", "inference_timeout",
                                                  "worker_start_timeout"):
            self.fault, self.detail = "", ""
        return res

    def take_camera_events(self) -> list:
        """Frames and bad camera messages the worker heard (a worker with its own cameras)."""
        return self.worker.take_camera_events() if self.worker is not None else []

    def _discard(self) -> None:
        try:
            self.worker.close(timeout=1.0)
        except Exception:  # closing a broken worker must not take the node down
            pass
        self.worker = None
        self.generation += 1
        self._dead_since = time.monotonic()

    def _restart(self) -> None:
        self.restarts += 1
        self._dead_since = None
        self.worker = self._factory()
        self._started = time.monotonic()

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()
            self.worker = None

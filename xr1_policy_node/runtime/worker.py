"""Inference workers: the policy runs off the control path, one request in flight at a time.

``ProcessWorker`` (the default) runs the JobRunner in its own process (multiprocessing spawn):
a Python thread doing inference would hold the GIL and stretch the 100 Hz control period.
Images go through one shared-memory block (written only while the worker is idle); requests
and results are JSON headers + raw arrays over a pipe (ipc.py), no pickle of data.
``ThreadWorker`` runs the same JobRunner in a thread; it exists to measure the difference.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import os
import queue
import threading
import time
from multiprocessing import shared_memory

import numpy as np

from xr1_policy_node.runtime.ipc import recv_message, send_message
from xr1_policy_node.runtime.jobs import (
    InferRequest,
    JobResult,
    JobRunner,
    PolicySpec,
    SolveRequest,
)

STARTING, READY, FAILED, DEAD = "starting", "ready", "failed", "dead"


class _Base:
    state: str = STARTING
    error: str = ""  # why the worker FAILED / is DEAD
    source: str = ""
    info: dict = {}  # noqa: RUF012 - replaced, never mutated: {"horizon", "max_prefix"}
    _busy_since: float | None = None

    @property
    def busy(self) -> bool:
        return self._busy_since is not None

    def busy_for(self) -> float:
        return 0.0 if self._busy_since is None else time.monotonic() - self._busy_since

    def can_submit(self) -> bool:
        return self.state == READY and not self.busy


# ---------------------------------------------------------------- process worker (child side)

def _worker_main(conn, spec_json: str, shm_name: str, keys: list[str], shape: list[int]) -> None:
    """Entry point of the spawned worker process."""
    spec = PolicySpec(**json.loads(spec_json))
    if spec.nice > 0:
        os.nice(spec.nice)  # before loading: the load is CPU-heavy too
    shm = shared_memory.SharedMemory(name=shm_name)
    images = np.ndarray((len(keys), *shape), dtype=np.uint8, buffer=shm.buf)
    try:
        try:
            runner = JobRunner(spec)
        except Exception as e:
            send_message(conn, {"kind": "load_error", "detail": f"{type(e).__name__}: {e}"})
            return
        send_message(conn, {"kind": "ready", "source": runner.source, "info": runner.info})
        while True:
            try:
                header, arrays = recv_message(conn)
            except (EOFError, OSError):
                return  # parent gone
            if header["kind"] == "stop":
                return
            if header["kind"] == "infer":
                req = InferRequest(
                    request_id=header["request_id"], episode_id=header["episode_id"],
                    stamp=header["stamp"], q=arrays["q"],
                    images={k: images[i].copy() for i, k in enumerate(keys)},
                    instruction=header["instruction"], warm_q=arrays["warm_q"],
                    prefix_actions=arrays.get("prefix_actions"),
                    prefix_reference_q=arrays.get("prefix_reference_q"),
                    solve_ik=header.get("solve_ik", True),
                    plan_first=header.get("plan_first", 0))
                res = runner.infer(req)
            else:
                res = runner.solve(SolveRequest(
                    request_id=header["request_id"], episode_id=header["episode_id"],
                    stamp=header["stamp"], actions=arrays["actions"],
                    reference_q=arrays["reference_q"], warm_q=arrays["warm_q"]))
            _send_result(conn, res)
            if (rest := runner.finish()) is not None:  # the plan's remaining steps
                _send_result(conn, rest)
    finally:
        del images
        shm.close()


_RESULT_ARRAYS = ("actions", "reference_q", "positions", "base_twist")


def _send_result(conn, res: JobResult) -> None:
    header = {f.name: getattr(res, f.name) for f in dataclasses.fields(res)
              if f.name not in _RESULT_ARRAYS}
    header["kind"] = "result"
    arrays = {n: getattr(res, n) for n in _RESULT_ARRAYS if getattr(res, n) is not None}
    send_message(conn, header, arrays)


def _result_from(header: dict, arrays: dict[str, np.ndarray]) -> JobResult:
    names = {f.name for f in dataclasses.fields(JobResult)}
    return JobResult(**{k: v for k, v in header.items() if k in names},
                     **{k: np.array(v) for k, v in arrays.items()})


# ---------------------------------------------------------------- process worker (parent side)

class ProcessWorker(_Base):
    """A spawned worker process; poll() from the control loop never blocks."""

    def __init__(self, spec: PolicySpec, camera_keys: tuple[str, ...],
                 image_shape: tuple[int, int]) -> None:
        self._keys = tuple(camera_keys)
        self._shape = (image_shape[0], image_shape[1], 3)
        size = max(1, int(np.prod(self._shape)) * len(self._keys))  # executor: no images
        self._shm = shared_memory.SharedMemory(create=True, size=size)
        self._images = np.ndarray((len(self._keys), *self._shape), dtype=np.uint8,
                                  buffer=self._shm.buf)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(
            target=_worker_main, name="xr1-inference-worker", daemon=True,
            args=(child, json.dumps(dataclasses.asdict(spec)), self._shm.name,
                  list(self._keys), list(self._shape)))
        self._proc.start()
        child.close()
        self.state = STARTING
        self._started = time.monotonic()

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def submit(self, req: InferRequest | SolveRequest) -> bool:
        if not self.can_submit():
            return False
        header = {"request_id": req.request_id, "episode_id": req.episode_id,
                  "stamp": req.stamp}
        if isinstance(req, InferRequest):
            for i, k in enumerate(self._keys):
                self._images[i] = req.images[k]
            header.update(kind="infer", instruction=req.instruction, solve_ik=req.solve_ik,
                          plan_first=req.plan_first)
            arrays = {"q": req.q, "warm_q": req.warm_q}
            if req.prefix_actions is not None and len(req.prefix_actions):
                arrays["prefix_actions"] = np.asarray(req.prefix_actions, dtype=np.float32)
                arrays["prefix_reference_q"] = np.asarray(req.prefix_reference_q)
        else:
            header["kind"] = "solve"
            arrays = {"actions": req.actions, "reference_q": req.reference_q,
                      "warm_q": req.warm_q}
        try:
            send_message(self._conn, header, arrays)
        except (BrokenPipeError, OSError) as e:
            self._die(f"worker pipe closed: {e}")
            return False
        self._busy_since = time.monotonic()
        return True

    def poll(self) -> JobResult | None:
        """A finished result if one is waiting; updates state (ready / failed / dead)."""
        try:
            while self._conn.poll(0):
                header, arrays = recv_message(self._conn)
                kind = header["kind"]
                if kind == "ready":
                    self.state, self.source = READY, header["source"]
                    self.info = header["info"]
                elif kind == "load_error":
                    self.state, self.error = FAILED, header["detail"]
                    self._proc.join(timeout=5)  # it exits after reporting: reap it
                elif kind == "result":
                    res = _result_from(header, arrays)
                    if res.complete:  # busy until the last part of a plan is in
                        self._busy_since = None
                    return res
        except (EOFError, OSError) as e:
            self._die(f"worker pipe closed: {e}")
        if self.state in (STARTING, READY) and not self._proc.is_alive():
            self._die(f"worker process exited with code {self._proc.exitcode}")
        return None

    def _die(self, why: str) -> None:
        if self.state != FAILED:
            self.state, self.error = DEAD, why
        self._busy_since = None

    def close(self, timeout: float = 3.0) -> None:
        if self._proc.is_alive():
            try:
                send_message(self._conn, {"kind": "stop"})
            except (BrokenPipeError, OSError):
                pass
            self._proc.join(timeout)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(timeout)
        self._conn.close()
        del self._images
        self._shm.close()
        self._shm.unlink()
        self.state = DEAD


# ---------------------------------------------------------------- thread worker

class ThreadWorker(_Base):
    """Same contract as ProcessWorker, in a thread of this process (holds the GIL)."""

    def __init__(self, spec: PolicySpec) -> None:
        self._spec = spec
        self._requests: queue.Queue = queue.Queue()
        self._results: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="xr1-inference-thread",
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            runner = JobRunner(self._spec)
        except Exception as e:
            self.state, self.error = FAILED, f"{type(e).__name__}: {e}"
            return
        self.source, self.info, self.state = runner.source, runner.info, READY
        while (req := self._requests.get()) is not None:
            res = runner.infer(req) if isinstance(req, InferRequest) else runner.solve(req)
            self._results.put(res)
            if (rest := runner.finish()) is not None:
                self._results.put(rest)

    def submit(self, req: InferRequest | SolveRequest) -> bool:
        if not self.can_submit():
            return False
        self._busy_since = time.monotonic()
        self._requests.put(req)
        return True

    def poll(self) -> JobResult | None:
        try:
            res = self._results.get_nowait()
        except queue.Empty:
            return None
        if res.complete:
            self._busy_since = None
        return res

    def close(self, timeout: float = 3.0) -> None:
        self._requests.put(None)
        self._thread.join(timeout)
        self.state = DEAD

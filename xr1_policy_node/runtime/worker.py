"""Inference workers: the policy runs off the control path, one request in flight at a time.

``ProcessWorker`` (the default) runs the JobRunner in its own process (multiprocessing spawn):
a Python thread doing inference would hold the GIL and stretch the 100 Hz control period.
Images go through one shared-memory block (written only while the worker is idle); requests
and results are JSON headers + raw arrays over a pipe (ipc.py), no pickle of data.
``ThreadWorker`` runs the same JobRunner in a thread; it exists to measure the difference.
Both also take a ``BatchRequest`` (the fleet role: one request per robot, answered by one
``BatchResult``); a process worker for batches has one image block per robot (``slots``).

With ``camera_topics`` the process worker subscribes to the cameras itself (camera_feed.py):
images never enter the control process, which hears of each frame (sequence number, stamp,
receive time) through the pipe and names the frames a request wants; no shared memory then.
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
    BatchRequest,
    BatchResult,
    InferRequest,
    JobResult,
    JobRunner,
    PolicySpec,
    SolveRequest,
)
from xr1_policy_node.runtime.rt_priority import normal_scheduling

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

    def take_camera_events(self) -> list:
        return []  # only a process worker with camera_topics hears the cameras itself


# ---------------------------------------------------------------- process worker (child side)

def _worker_main(conn, spec_json: str, shm_name: str, keys: list[str], shape: list[int],
                 slots: int = 1, camera_topics: dict[str, str] | None = None,
                 camera_node: tuple[str, str] = ("xr1_camera_feed", "/")) -> None:
    """Entry point of the spawned worker process."""
    spec = PolicySpec(**json.loads(spec_json))
    normal_scheduling()  # spawned from a SCHED_FIFO thread (executor_priority) it inherits that
    if spec.nice > 0:
        os.nice(spec.nice)  # before loading: the load is CPU-heavy too
    shm = shared_memory.SharedMemory(name=shm_name)
    views = 0 if camera_topics else len(keys)  # with its own cameras the block is unused
    images = np.ndarray((slots, views, *shape), dtype=np.uint8, buffer=shm.buf)
    pipe = _LockedPipe(conn)  # the camera thread sends too
    feed = None
    try:
        try:
            runner = JobRunner(spec)
        except Exception as e:
            pipe.send({"kind": "load_error", "detail": f"{type(e).__name__}: {e}"})
            return
        store = None
        if camera_topics:
            from xr1_policy_node.runtime.camera_feed import CameraFeed, FrameStore

            store = FrameStore(tuple(keys), tuple(shape))
            feed = CameraFeed(camera_topics, store,
                              lambda f: pipe.send({"kind": "frame", **dataclasses.asdict(f)}),
                              lambda e: pipe.send({"kind": "frame_error", **dataclasses.asdict(e)}),
                              *camera_node)
        pipe.send({"kind": "ready", "source": runner.source, "info": runner.info})
        while True:
            try:
                header, arrays = recv_message(conn)
            except (EOFError, OSError):
                return  # parent gone
            if header["kind"] == "stop":
                return
            if header["kind"] == "infer":
                frames = header.get("frames")
                views = store.images(frames) if frames and store is not None else None
                if frames and views is None:
                    pipe.result(JobResult(header["request_id"], header["episode_id"],
                                          header["stamp"], error="frame_lost",
                                          detail=f"frames {frames} are no longer kept"))
                    continue
                req = _infer_request(header, arrays, images[0], keys, views=views)
                pipe.result(runner.infer(req))
                if (rest := runner.finish()) is not None:  # the plan's remaining steps
                    pipe.result(rest)
            elif header["kind"] == "infer_batch":
                reqs = [_infer_request(item, arrays, images[i], keys, f".{i}")
                        for i, item in enumerate(header["items"])]
                pipe.batch_result(runner.infer_batch(reqs))
            else:
                pipe.result(runner.solve(SolveRequest(
                    request_id=header["request_id"], episode_id=header["episode_id"],
                    stamp=header["stamp"], actions=arrays["actions"],
                    reference_q=arrays["reference_q"], warm_q=arrays["warm_q"])))
    finally:
        if feed is not None:
            feed.close()
        del images
        shm.close()


class _LockedPipe:
    """The child's end of the pipe, shared by the main loop and the camera thread: a message
    (header and arrays) leaves whole."""

    def __init__(self, conn) -> None:
        self._conn, self._lock = conn, threading.Lock()

    def send(self, header: dict, arrays: dict | None = None) -> None:
        with self._lock:
            send_message(self._conn, header, arrays)

    def result(self, res: JobResult) -> None:
        header, arrays = _result_payload(res)
        self.send({**header, "kind": "result"}, arrays)

    def batch_result(self, results: list[JobResult]) -> None:
        headers, arrays = [], {}
        for i, res in enumerate(results):
            header, more = _result_payload(res, f".{i}")
            headers.append(header)
            arrays.update(more)
        self.send({"kind": "batch_result", "results": headers}, arrays)


def _infer_request(header: dict, arrays: dict, images: np.ndarray, keys: list[str],
                   suffix: str = "", views: dict[str, np.ndarray] | None = None) -> InferRequest:
    """The InferRequest of a header (and its arrays named NAME + suffix, images of one slot,
    or `views`: the frames the worker's own camera feed kept)."""
    return InferRequest(
        request_id=header["request_id"], episode_id=header["episode_id"],
        stamp=header["stamp"], q=arrays["q" + suffix],
        images=views if views is not None else {k: images[i].copy() for i, k in enumerate(keys)},
        instruction=header["instruction"], warm_q=arrays["warm_q" + suffix],
        prefix_actions=arrays.get("prefix_actions" + suffix),
        prefix_reference_q=arrays.get("prefix_reference_q" + suffix),
        solve_ik=header.get("solve_ik", True), plan_first=header.get("plan_first", 0))


def _infer_payload(req: InferRequest, suffix: str = "") -> tuple[dict, dict]:
    """Header and arrays of an InferRequest (its images go through shared memory)."""
    header = {"request_id": req.request_id, "episode_id": req.episode_id, "stamp": req.stamp,
              "instruction": req.instruction, "solve_ik": req.solve_ik,
              "plan_first": req.plan_first}
    if req.frames:
        header["frames"] = dict(req.frames)
    arrays = {"q" + suffix: req.q, "warm_q" + suffix: req.warm_q}
    if req.prefix_actions is not None and len(req.prefix_actions):
        arrays["prefix_actions" + suffix] = np.asarray(req.prefix_actions, dtype=np.float32)
        arrays["prefix_reference_q" + suffix] = np.asarray(req.prefix_reference_q)
    return header, arrays


_RESULT_ARRAYS = ("actions", "reference_q", "positions", "base_twist")


def _result_payload(res: JobResult, suffix: str = "") -> tuple[dict, dict]:
    header = {f.name: getattr(res, f.name) for f in dataclasses.fields(res)
              if f.name not in _RESULT_ARRAYS}
    arrays = {n + suffix: getattr(res, n) for n in _RESULT_ARRAYS if getattr(res, n) is not None}
    return header, arrays


def _result_from(header: dict, arrays: dict[str, np.ndarray], suffix: str = "") -> JobResult:
    names = {f.name for f in dataclasses.fields(JobResult)}
    return JobResult(**{k: v for k, v in header.items() if k in names},
                     **{n: np.array(arrays[n + suffix]) for n in _RESULT_ARRAYS
                        if n + suffix in arrays})


# ---------------------------------------------------------------- process worker (parent side)

class ProcessWorker(_Base):
    """A spawned worker process; poll() from the control loop never blocks."""

    def __init__(self, spec: PolicySpec, camera_keys: tuple[str, ...],
                 image_shape: tuple[int, int], slots: int = 1,
                 camera_topics: dict[str, str] | None = None,
                 camera_node: tuple[str, str] = ("xr1_camera_feed", "/")) -> None:
        """`slots`: the most requests of one BatchRequest (one image block each).
        `camera_topics`: key -> resolved topic name, for the worker to subscribe to itself
        with a node named `camera_node` (name, namespace)."""
        self._keys = tuple(camera_keys)
        self._shape = (image_shape[0], image_shape[1], 3)
        self._slots = max(1, slots)
        self._camera_events: list = []  # FrameInfo / FrameError, until take_camera_events()
        own = bool(camera_topics)
        views = 0 if own else len(self._keys)  # with its own cameras no image is handed over
        size = max(1, int(np.prod(self._shape)) * views * self._slots)  # executor: 0
        self._shm = shared_memory.SharedMemory(create=True, size=size)
        self._images = np.ndarray((self._slots, views, *self._shape), dtype=np.uint8,
                                  buffer=self._shm.buf)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(
            target=_worker_main, name="xr1-inference-worker", daemon=True,
            args=(child, json.dumps(dataclasses.asdict(spec)), self._shm.name,
                  list(self._keys), list(self._shape), self._slots,
                  dict(camera_topics) if own else None, tuple(camera_node)))
        self._proc.start()
        child.close()
        self.state = STARTING
        self._started = time.monotonic()

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def submit(self, req: InferRequest | SolveRequest | BatchRequest) -> bool:
        if not self.can_submit():
            return False
        if isinstance(req, BatchRequest):
            if not 0 < len(req.items) <= self._slots:
                raise ValueError(f"a batch of {len(req.items)} for {self._slots} image slots")
            header, arrays = {"kind": "infer_batch", "items": []}, {}
            for i, item in enumerate(req.items):
                self._put_images(i, item)
                item_header, item_arrays = _infer_payload(item, f".{i}")
                header["items"].append(item_header)
                arrays.update(item_arrays)
        elif isinstance(req, InferRequest):
            if not req.frames:  # else the worker has the frames the request names
                self._put_images(0, req)
            header, arrays = _infer_payload(req)
            header["kind"] = "infer"
        else:
            header = {"kind": "solve", "request_id": req.request_id,
                      "episode_id": req.episode_id, "stamp": req.stamp}
            arrays = {"actions": req.actions, "reference_q": req.reference_q,
                      "warm_q": req.warm_q}
        try:
            send_message(self._conn, header, arrays)
        except (BrokenPipeError, OSError) as e:
            self._die(f"worker pipe closed: {e}")
            return False
        self._busy_since = time.monotonic()
        return True

    def _put_images(self, slot: int, req: InferRequest) -> None:
        for i, k in enumerate(self._keys):
            self._images[slot, i] = req.images[k]

    def poll(self) -> JobResult | BatchResult | None:
        """A finished result if one is waiting; updates state (ready / failed / dead)."""
        try:
            while self._conn.poll(0):
                header, arrays = recv_message(self._conn)
                kind = header["kind"]
                if kind in ("frame", "frame_error"):
                    self._camera_events.append(_camera_event(header))
                elif kind == "ready":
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
                elif kind == "batch_result":
                    self._busy_since = None
                    return BatchResult(tuple(_result_from(h, arrays, f".{i}")
                                             for i, h in enumerate(header["results"])))
        except (EOFError, OSError) as e:
            self._die(f"worker pipe closed: {e}")
        if self.state in (STARTING, READY) and not self._proc.is_alive():
            self._die(f"worker process exited with code {self._proc.exitcode}")
        return None

    def take_camera_events(self) -> list:
        """The frames (FrameInfo) and bad camera messages (FrameError) heard since the last
        call, oldest first; read by poll(), so call it after poll()."""
        out, self._camera_events = self._camera_events, []
        return out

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


def _camera_event(header: dict):
    from xr1_policy_node.runtime.camera_feed import FrameError, FrameInfo

    if header["kind"] == "frame":
        return FrameInfo(header["key"], header["seq"], header["stamp"], header["received_mono"])
    return FrameError(header["key"], header["code"], header["detail"])


# ---------------------------------------------------------------- thread worker

def run_job(runner: JobRunner, req) -> JobResult | BatchResult:
    """What a worker answers to `req` (an infer, solve or batch request)."""
    if isinstance(req, BatchRequest):
        return BatchResult(tuple(runner.infer_batch(list(req.items))))
    return runner.infer(req) if isinstance(req, InferRequest) else runner.solve(req)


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
        normal_scheduling()  # started from a SCHED_FIFO thread (executor_priority)
        try:
            runner = JobRunner(self._spec)
        except Exception as e:
            self.state, self.error = FAILED, f"{type(e).__name__}: {e}"
            return
        self.source, self.info, self.state = runner.source, runner.info, READY
        while (req := self._requests.get()) is not None:
            self._results.put(run_job(runner, req))
            if (rest := runner.finish()) is not None:  # the plan's remaining steps
                self._results.put(rest)

    def submit(self, req: InferRequest | SolveRequest | BatchRequest) -> bool:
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

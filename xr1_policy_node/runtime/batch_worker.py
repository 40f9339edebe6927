"""BatchFront: one inference worker shared by the robots of the fleet role, requests batched.

Each robot's Controller (inference role) gets a ``BatchPort``: the interface its
RequestTracker and InferenceLoop use on a WorkerSupervisor (generation, fault, detail, state,
source, restarts, can_submit, submit, poll, policy_info, close). A port holds at most one
request; the front sends the pending ones to the worker as one ``BatchRequest`` and hands each
port its own ``JobResult``. The worker itself (process or thread, restarted when it dies or
hangs) sits behind one WorkerSupervisor, so a worker fault is every robot's fault; a model
fault of one item (NaN, a bad observation) comes back in that item's result only.

The node calls ``collect`` at every control tick before the robots tick (results reach their
ports, so a robot that got its chunk can ask again in the same tick) and ``send_due`` after.
When a batch goes (``send_due``):
- at once when every open port has a request pending, or `max_batch` are pending;
- else when the oldest pending request would wait longer than `window_s` by waiting for the
  next pump (`tick_s` later): no request waits longer than the window for batch-mates (a
  window below `tick_s` batches the requests of one tick; the time the other robots' ticks of
  that period take still counts in the measured `max_wait`);
- never while the worker is busy: then no port accepts a request (`can_submit` is False, as
  for one robot's supervisor), so each robot's observation is taken when the worker is free.
A robot with stale inputs, an e-stop or no episode submits nothing, so it is simply not in the
batch. Pending requests go oldest first (FIFO by the tick they came in), robots that came in the
same tick least recently served first (round robin), so with `max_batch` below the number of
robots the ones left over lead the next batch: none starves.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import NamedTuple

from xr1_policy_node.runtime.jobs import BatchRequest, BatchResult, InferRequest, JobResult
from xr1_policy_node.runtime.supervisor import WorkerSupervisor


class _Pending(NamedTuple):
    port: BatchPort
    request: InferRequest
    since: float  # front clock
    tick: int  # collect() calls before it came in


class BatchFront:
    def __init__(self, supervisor: WorkerSupervisor, window_s: float, tick_s: float,
                 max_batch: int = 0, clock: Callable[[], float] = time.monotonic) -> None:
        self.supervisor = supervisor
        self.window_s, self.tick_s, self.max_batch = window_s, tick_s, max_batch
        self._clock = clock
        self._ports: list[BatchPort] = []
        self._queue: deque[_Pending] = deque()
        self._in_worker: list[BatchPort | None] | None = None  # the ports of the batch being served
        self._generation = supervisor.generation
        self._ticks = 0  # collect() calls
        self._served = 0  # requests sent so far (their order decides ties)
        # Statistics: batches sent, their sizes, the longest a request waited to be sent [s].
        self.batches = 0
        self.sizes: dict[int, int] = {}
        self.max_wait = 0.0

    def port(self, name: str) -> BatchPort:
        p = BatchPort(self, name)
        self._ports.append(p)
        return p

    @property
    def ports(self) -> tuple[BatchPort, ...]:
        return tuple(self._ports)

    def pump(self) -> None:
        """`collect`, then `send_due`."""
        self.collect()
        self.send_due()

    def collect(self) -> None:
        """Poll the worker; a finished batch gives each port its own result."""
        self._ticks += 1
        res = self.supervisor.poll()
        self._follow_worker()
        if res is not None and self._in_worker is not None:
            ports, self._in_worker = self._in_worker, None
            results = res.results if isinstance(res, BatchResult) else (res,)
            for port, r in zip(ports, results, strict=False):
                if port is not None:  # None: the robot left while its request was served
                    port._result = r

    def close(self) -> None:
        self._queue.clear()
        self._in_worker = None
        self.supervisor.close()

    # ------------------------------------------------------------------ for the ports
    def _accepting(self) -> bool:
        self._follow_worker()
        return self._in_worker is None and self.supervisor.can_submit()

    def _enqueue(self, port: BatchPort, req: InferRequest) -> None:
        # A robot's RequestTracker submits again only after abandoning its request (a new
        # instruction, an e-stop): one still waiting here is replaced, keeping its place.
        old = next((p for p in self._queue if p.port is port), None)
        if old is None:
            self._queue.append(_Pending(port, req, self._clock(), self._ticks))
        else:
            self._queue = deque(p._replace(request=req) if p is old else p for p in self._queue)

    def _in_worker_has(self, port: BatchPort) -> bool:
        return self._in_worker is not None and port in self._in_worker

    def _pending(self, port: BatchPort) -> bool:
        return any(p.port is port for p in self._queue) or self._in_worker_has(port)

    def _forget(self, port: BatchPort) -> None:
        self._queue = deque(p for p in self._queue if p.port is not port)
        if self._in_worker is not None:
            self._in_worker = [None if p is port else p for p in self._in_worker]

    # ------------------------------------------------------------------ batching
    def send_due(self) -> None:
        """Send the pending requests as one batch if the rules above say it is time."""
        if not self._queue or not self._accepting():
            return
        now = self._clock()
        open_ports = sum(not p.closed for p in self._ports)
        n = len(self._queue)
        full = n >= open_ports or (self.max_batch and n >= self.max_batch)
        oldest = min(p.since for p in self._queue)
        late = now - oldest + self.tick_s > self.window_s + 1e-9
        if not (full or late):
            return
        order = sorted(self._queue, key=lambda p: (p.tick, p.port._last_served))
        take, rest = order[:self.max_batch or n], order[self.max_batch or n:]
        if not self.supervisor.submit(BatchRequest(tuple(p.request for p in take))):
            return
        self._queue = deque(rest)
        self._in_worker = [p.port for p in take]
        for p in take:
            p.port._last_served = self._served
            self._served += 1
        self.batches += 1
        self.sizes[len(take)] = self.sizes.get(len(take), 0) + 1
        self.max_wait = max(self.max_wait, now - min(p.since for p in take))

    def _follow_worker(self) -> None:
        # A discarded worker (dead, hung) answers nothing it had; what waited is void too:
        # every port's RequestTracker abandons its request on the generation change.
        if self.supervisor.generation != self._generation:
            self._generation = self.supervisor.generation
            self._queue.clear()
            self._in_worker = None


def _shared(name: str) -> property:
    return property(lambda port: getattr(port._front.supervisor, name))


class BatchPort:
    """One robot's view of the shared worker: what a WorkerSupervisor offers one Controller."""

    def __init__(self, front: BatchFront, name: str) -> None:
        self._front = front
        self.name = name
        self.closed = False
        self._result: JobResult | None = None
        self._last_served = -1  # BatchFront's count of requests sent when this one's went

    # The worker's health is every robot's: these are the shared supervisor's.
    generation = _shared("generation")
    fault = _shared("fault")
    detail = _shared("detail")
    state = _shared("state")
    source = _shared("source")
    restarts = _shared("restarts")
    ready = _shared("ready")

    def policy_info(self) -> dict:
        return self._front.supervisor.policy_info()

    @property
    def busy(self) -> bool:
        """This robot's request waits for its batch or is in the worker."""
        return self._front._pending(self)

    def can_submit(self) -> bool:
        """The worker is free and this robot's last request is not in it (one still waiting
        for its batch is replaced by the next: see BatchFront._enqueue)."""
        return not self.closed and not self._front._in_worker_has(self) and self._front._accepting()

    def submit(self, req: InferRequest) -> bool:
        if not self.can_submit():
            return False
        self._front._enqueue(self, req)
        return True

    def poll(self) -> JobResult | None:
        """This robot's result, once its batch is back (BatchFront.pump hands it over)."""
        res, self._result = self._result, None
        return res

    def take_camera_events(self) -> list:
        return []  # the fleet node hands each robot's images over with its request

    def close(self, timeout: float = 0.0) -> None:
        """This robot leaves; the worker stays (BatchFront.close stops it)."""
        self.closed = True
        self._result = None
        self._front._forget(self)

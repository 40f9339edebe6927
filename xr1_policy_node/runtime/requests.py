"""RequestTracker: request ids and the one request in flight to the worker.

An answer counts only if it answers the request in flight; a request is abandoned (its answer
ignored) on a new instruction, an e-stop, a clock jump, or when the worker that had it is gone.
"""

from __future__ import annotations

from typing import NamedTuple

from xr1_policy_node.runtime.jobs import JobResult


class InFlight(NamedTuple):
    request_id: int
    episode_id: int
    image_stamp: float  # oldest image of the observation (nan for a solve request)
    chunk: object = None  # what the answer completes (a Chunk for a solve request)
    sent_at: float = float("nan")  # node clock
    image_received: float = float("nan")  # when the oldest image reached the node


class RequestTracker:
    def __init__(self, supervisor) -> None:
        self.supervisor = supervisor  # a WorkerHandle (WorkerSupervisor, or a BatchPort)
        self._next_id = 1
        self._generation = supervisor.generation
        self.in_flight: InFlight | None = None
        self.completing: InFlight | None = None  # answered with part of its plan; rest due

    def new_id(self) -> int:
        self._next_id += 1
        return self._next_id - 1

    def can_submit(self) -> bool:
        self._follow_worker()
        return self.in_flight is None and self.supervisor.can_submit()

    def submit(self, request, episode_id: int, image_stamp: float, now: float, chunk=None,
               image_received: float = float("nan")) -> bool:
        if not self.supervisor.submit(request):
            return False
        self.in_flight = InFlight(request.request_id, episode_id, image_stamp, chunk, now,
                                  image_received)
        return True

    def answer(self, res: JobResult | None) -> InFlight | None:
        """The request `res` answers: the one in flight (now no longer in flight), or for the
        rest of a plan (res.first_row > 0) the one answered with its first part; else None."""
        self._follow_worker()
        if res is None:
            return None
        if res.first_row > 0:
            done = self.completing
            if done is None or res.request_id != done.request_id:
                return None
            self.completing = None
            return done
        if self.in_flight is None or res.request_id != self.in_flight.request_id:
            return None
        done, self.in_flight = self.in_flight, None
        self.completing = None if res.complete or res.error else done
        return done

    def abandon(self) -> None:
        self.in_flight = self.completing = None

    def _follow_worker(self) -> None:
        # A worker that died or hung with our request will never answer it.
        if self.supervisor.generation != self._generation:
            self._generation = self.supervisor.generation
            self.in_flight = self.completing = None

"""The fault book: the one place that knows which faults hold the robot and what clears each.

| kind   | codes                                            | holds | cleared by                      |
|--------|--------------------------------------------------|-------|---------------------------------|
| model  | model_nan, model_error, ik_error, ik_nan,        | yes   | a new instruction, ~/reset_faults|
|        | chunk_nan                                        |       | or a good result; then inference|
|        |                                                  |       | is retried                      |
| worker | checkpoint_load_failed, worker_dead,             | yes   | the worker (they mirror the     |
|        | inference_timeout, worker_start_timeout          |       | supervisor's fault every tick)  |
| stale  | stale:<input> (ObservationBuffer)                | yes   | fresh data returning            |
| estop  | estop (the controller's latch)                   | yes   | the release only                |
| event  | bad_image:<key>, bad_joint_state, bad_chunk,     | no    | shown EVENT_SHOW_S, then gone   |
|        | instruction codes, time_jump, frame_lost, ...    |       | (frame_lost: the request is     |
|        |                                                  |       | sent again with newer frames)   |

Stale inputs and the e-stop live with their owners (the buffer, the controller); the book keeps
the latched model and worker faults and the events, with a detail string for each.
"""

from __future__ import annotations

MODEL_FAULTS = ("model_nan", "model_error", "ik_error", "ik_nan", "chunk_nan")
WORKER_FAULTS = ("checkpoint_load_failed", "worker_dead", "inference_timeout",
                 "worker_start_timeout")
EVENT_SHOW_S = 5.0  # how long a one-off fault (bad message) stays in the status


class FaultBook:
    def __init__(self) -> None:
        self._latched: dict[str, str] = {}  # code -> detail
        self._events: dict[str, float] = {}  # code -> shown until (node time)
        self._details: dict[str, str] = {}  # last detail of every code seen

    # ------------------------------------------------------------------ recording
    def latch(self, code: str, detail: str) -> None:
        """A model fault (a result's error code): holds until cleared."""
        if code in WORKER_FAULTS:
            raise ValueError(f"{code} is a worker fault: follow_worker() sets it")
        self._latched[code] = detail
        self._details[code] = detail

    def event(self, code: str, detail: str, now: float) -> None:
        """A one-off fault (a bad message): reported for EVENT_SHOW_S, never holds."""
        self._events[code] = now + EVENT_SHOW_S
        self._details[code] = detail

    def follow_worker(self, fault: str, detail: str) -> None:
        """Mirror the supervisor's fault ("" when the worker is fine)."""
        for code in WORKER_FAULTS:
            self._latched.pop(code, None)
        if fault:
            self._latched[fault] = detail
            self._details[fault] = detail

    # ------------------------------------------------------------------ clearing
    def clear_model_faults(self) -> list[str]:
        """A new instruction, ~/reset_faults or a good result: returns the codes cleared."""
        cleared = [code for code in MODEL_FAULTS if code in self._latched]
        for code in cleared:
            self._latched.pop(code)
        return cleared

    def forget_events(self) -> None:
        """The clock jumped back: event deadlines are on the old time line."""
        self._events.clear()

    # ------------------------------------------------------------------ queries
    @property
    def holding(self) -> bool:
        """A latched fault holds the robot."""
        return bool(self._latched)

    def latched(self) -> list[str]:
        return list(self._latched)

    def events(self, now: float) -> list[str]:
        return [code for code, until in self._events.items() if until >= now]

    def details(self) -> dict[str, str]:
        return dict(self._details)

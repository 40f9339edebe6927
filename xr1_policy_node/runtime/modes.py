"""The node's modes (the values of xr1_msgs/PolicyStatus MODE_*) and the status snapshot."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum


class Mode(IntEnum):
    IDLE = 0  # no instruction (or paused): holding
    WAITING = 1  # instruction given, waiting for fresh observations or a first chunk
    RUNNING = 2
    DEGRADED = 3  # slowed chunk clock / waiting at the end of the committed prefix
    HOLDING = 4  # holding because of a fault
    ESTOP = 5  # latched emergency stop


@dataclass(frozen=True)
class StatusSnapshot:
    """Everything /xr1/status and /diagnostics report; latencies in seconds (NaN: no data)."""

    stamp: float
    mode: Mode
    instruction: str
    episode_id: int
    dry_run: bool
    estop: bool
    chunk_id: int
    chunk_step: int
    chunks_received: int
    chunks_dropped: int
    actions_dropped: int
    commands_published: int
    clamps_total: int
    preprocess_latency_p50: float
    preprocess_latency_p99: float
    inference_latency_p50: float
    inference_latency_p99: float
    end_to_end_latency_p50: float
    end_to_end_latency_p99: float
    faults: tuple[str, ...]
    # Extras for /diagnostics.
    chunk_clock_scale: float = 1.0
    control_period_p50: float = float("nan")
    control_period_p99: float = float("nan")
    control_period_max: float = float("nan")
    obs_to_chunk_p50: float = float("nan")
    obs_to_chunk_p99: float = float("nan")
    worker_state: str = ""
    worker_restarts: int = 0
    fault_details: dict[str, str] = field(default_factory=dict)
    # Counts since start for /diagnostics: smoother errors and underruns, rejected inputs by code.
    counters: dict[str, int] = field(default_factory=dict)
    # Stage of runtime/stats.py STAGES -> (p50, p99) seconds: where end-to-end latency goes.
    latency_stages: dict[str, tuple[float, float]] = field(default_factory=dict)

"""xr1_msgs/PolicyStatus helpers: mode constants by name and back."""

from __future__ import annotations

from xr1_msgs.msg import PolicyStatus

from xr1_msgs_py.errors import MessageError

_T = "xr1_msgs/PolicyStatus"


def _modes() -> dict[int, str]:
    # The generated metaclass keeps the .msg constants; reading them keeps this in sync.
    consts = type(PolicyStatus).__dict__["_Metaclass_PolicyStatus__constants"]
    return {v: k[len("MODE_"):] for k, v in consts.items() if k.startswith("MODE_")}


MODE_NAMES: dict[int, str] = _modes()  # {0: "IDLE", 1: "WAITING", 2: "RUNNING", ...}
MODES: dict[str, int] = {name: value for value, name in MODE_NAMES.items()}


def mode_name(mode: int) -> str:
    """ "RUNNING" for PolicyStatus.MODE_RUNNING; raises MessageError for an unknown mode."""
    try:
        return MODE_NAMES[mode]
    except KeyError:
        raise MessageError(_T, "mode", f"unknown mode {mode}; known {MODE_NAMES}") from None


def mode_value(name: str) -> int:
    """PolicyStatus.MODE_<NAME> of "RUNNING" (case-insensitive)."""
    try:
        return MODES[name.upper()]
    except KeyError:
        raise MessageError(_T, "mode_name", f"unknown mode {name!r}; known {sorted(MODES)}") from None


def set_mode(msg: PolicyStatus, mode: int) -> PolicyStatus:
    """Set `mode` and the matching `mode_name` together, so they never disagree."""
    msg.mode_name = mode_name(mode)
    msg.mode = mode
    return msg


def status_msg(s, stamp) -> PolicyStatus:
    """/xr1/status of a status snapshot (xr1_policy_node.runtime.modes.StatusSnapshot, read by
    attribute: this layer imports nothing of the node's); `s.mode` is an IntEnum of the
    MODE_* values; latencies in seconds."""
    m = PolicyStatus()
    m.header.stamp = stamp
    m.mode, m.mode_name = int(s.mode), s.mode.name
    m.instruction, m.episode_id = s.instruction, s.episode_id
    m.dry_run, m.estop = s.dry_run, s.estop
    m.chunk_id, m.chunk_step = s.chunk_id, s.chunk_step
    m.chunks_received, m.chunks_dropped = s.chunks_received, s.chunks_dropped
    m.actions_dropped, m.commands_published = s.actions_dropped, s.commands_published
    m.clamps_total = s.clamps_total
    for name in ("preprocess", "inference", "end_to_end"):
        for q in ("p50", "p99"):
            key = f"{name}_latency_{q}"
            setattr(m, key, float(getattr(s, key)))
    m.faults = list(s.faults)
    stages = list(s.latency_stages)
    m.latency_stages = stages
    m.latency_stages_p50 = [float(s.latency_stages[k][0]) for k in stages]
    m.latency_stages_p99 = [float(s.latency_stages[k][1]) for k in stages]
    return m

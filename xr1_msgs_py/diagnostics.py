"""diagnostic_msgs/DiagnosticArray of the policy node's status snapshot (/diagnostics)."""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from xr1_msgs.msg import PolicyStatus

_ERROR_MODES = (PolicyStatus.MODE_HOLDING, PolicyStatus.MODE_ESTOP)


def diagnostics_msg(s, name: str, stamp, extra: dict | None = None,
                    kind: str = "executor") -> DiagnosticArray:
    """One DiagnosticStatus "NAME: KIND" of a status snapshot `s` (read by attribute, as
    status.status_msg reads it): ERROR while holding or stopped, WARN with faults or degraded,
    else OK; every counter, latency percentile and fault detail as a key/value, `extra` too."""
    return diagnostics_array([diagnostics_status(s, name, extra, kind)], stamp)


def diagnostics_array(statuses: list[DiagnosticStatus], stamp) -> DiagnosticArray:
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = statuses
    return arr


def diagnostics_status(s, name: str, extra: dict | None = None,
                       kind: str = "executor") -> DiagnosticStatus:
    st = DiagnosticStatus()
    st.name = f"{name}: {kind}"
    st.hardware_id = "xr1"
    if int(s.mode) in _ERROR_MODES:
        st.level = DiagnosticStatus.ERROR
    elif s.faults or int(s.mode) == PolicyStatus.MODE_DEGRADED:
        st.level = DiagnosticStatus.WARN
    else:
        st.level = DiagnosticStatus.OK
    st.message = s.mode.name + (f" ({', '.join(s.faults)})" if s.faults else "")
    values = {
        "mode": s.mode.name, "episode_id": s.episode_id, "instruction": s.instruction,
        "chunks_received": s.chunks_received, "chunks_dropped": s.chunks_dropped,
        "actions_dropped": s.actions_dropped, "commands_published": s.commands_published,
        "clamps_total": s.clamps_total, "chunk_clock_scale": s.chunk_clock_scale,
        "worker_state": s.worker_state, "worker_restarts": s.worker_restarts,
    }
    for key in ("preprocess_latency", "inference_latency", "end_to_end_latency", "obs_to_chunk",
                "control_period"):
        for q in ("p50", "p99"):
            values[f"{key}_{q}"] = getattr(s, f"{key}_{q}")
    values["control_period_max"] = s.control_period_max
    for stage, (p50, p99) in s.latency_stages.items():
        values[f"latency.{stage}_p50"], values[f"latency.{stage}_p99"] = p50, p99
    values.update(s.counters)
    values.update(extra or {})
    for code in s.faults:
        values[f"fault.{code}"] = s.fault_details.get(code, "")
    st.values = [KeyValue(key=k, value=_fmt(v)) for k, v in values.items()]
    return st


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)

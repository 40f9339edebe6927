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

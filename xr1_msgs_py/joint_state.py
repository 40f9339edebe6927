"""sensor_msgs/JointState <-> numpy arrays in a given joint order."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from xr1_msgs_py.errors import MessageError
from xr1_msgs_py.stamps import stamp_to_sec, to_stamp

_T = "sensor_msgs/JointState"
_FIELDS = ("position", "velocity", "effort")


@dataclass(frozen=True)
class JointArrays:
    """Joint values in the order of `names`; None where the message left the field empty.

    Arrays are float64, shape (len(names),), read-only copies (not views of the message).
    `stamp` is the header stamp in seconds.
    """

    names: tuple[str, ...]
    position: np.ndarray | None
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None
    stamp: float = 0.0


def _check_unique(names: Sequence[str], msg_type: str, field: str) -> None:
    if len(set(names)) != len(names):
        seen: set[str] = set()
        dups = sorted({n for n in names if n in seen or seen.add(n)})
        raise MessageError(msg_type, field, f"duplicate joint names {dups}")


def joint_state_to_numpy(
    msg: JointState,
    names: Sequence[str] | None = None,
    require: Sequence[str] = ("position",),
) -> JointArrays:
    """Arrays of a JointState reordered to `names` (default: the message's own order).

    The message may name more joints than asked for (e.g. mimic joints); every asked name
    must be in it. ROS allows empty position / velocity / effort: those come back as None,
    unless listed in `require`, which raises. Raises MessageError naming the field for
    duplicate or missing names and for arrays whose length differs from `name`'s.
    """
    msg_names = list(msg.name)
    _check_unique(msg_names, _T, "name")
    n = len(msg_names)
    raw: dict[str, np.ndarray | None] = {}
    for field in _FIELDS:
        values = np.asarray(getattr(msg, field), dtype=np.float64)
        if values.size == 0:
            if field in require:
                raise MessageError(_T, field, f"is empty but required ({n} joints named)")
            raw[field] = None
        elif values.size != n:
            raise MessageError(_T, field, f"has {values.size} values for {n} names")
        else:
            raw[field] = values
    if names is None:
        order = tuple(msg_names)
        index = None
    else:
        order = tuple(names)
        _check_unique(order, "joint order", "names")
        lookup = {name: i for i, name in enumerate(msg_names)}
        missing = [name for name in order if name not in lookup]
        if missing:
            raise MessageError(_T, "name", f"missing joints {missing}")
        index = np.fromiter((lookup[name] for name in order), dtype=np.intp, count=len(order))
    out: dict[str, np.ndarray | None] = {}
    for field, values in raw.items():
        if values is not None:
            # Fancy indexing copies, so the result never aliases the message.
            values = values[index] if index is not None else values.copy()
            values.flags.writeable = False
        out[field] = values
    return JointArrays(names=order, stamp=stamp_to_sec(msg.header.stamp), **out)


def numpy_to_joint_state(
    names: Sequence[str],
    position: np.ndarray | Sequence[float] | None,
    velocity: np.ndarray | Sequence[float] | None = None,
    effort: np.ndarray | Sequence[float] | None = None,
    stamp: Time | float | None = None,
    frame_id: str = "",
) -> JointState:
    """JointState of 1-D arrays in the order of `names`; None leaves a field empty.

    Raises MessageError naming the field for duplicate names, a non-1-D array or a length
    that differs from len(names).
    """
    names = [str(n) for n in names]
    _check_unique(names, _T, "name")
    msg = JointState()
    msg.header.stamp = to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.name = names
    for field, values in zip(_FIELDS, (position, velocity, effort), strict=True):
        if values is None:
            continue
        arr = np.asarray(values, dtype=np.float64)
        if arr.ndim != 1 or arr.shape[0] != len(names):
            raise MessageError(_T, field, f"array of shape {arr.shape} for {len(names)} names")
        # One memcpy into the message's array.array('d') (float64 native order, same as 'd').
        getattr(msg, field).frombytes(np.ascontiguousarray(arr).view(np.uint8))
    return msg

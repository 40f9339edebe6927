"""builtin_interfaces/Time <-> seconds (float) and nanoseconds (int, exact)."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time

from xr1_msgs_py.errors import MessageError

_NS = 1_000_000_000
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def stamp_to_ns(stamp: Time) -> int:
    """Exact nanoseconds of a Time message."""
    return stamp.sec * _NS + stamp.nanosec


def stamp_to_sec(stamp: Time) -> float:
    """Seconds of a Time message (float64: exact to ~1 us for today's epoch times)."""
    return stamp.sec + stamp.nanosec * 1e-9


def ns_to_stamp(ns: int) -> Time:
    """Time message of an integer number of nanoseconds (exact)."""
    sec, nanosec = divmod(int(ns), _NS)  # nanosec always in [0, 1e9), as Time requires
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise MessageError("builtin_interfaces/Time", "sec", f"{sec} s does not fit int32")
    return Time(sec=sec, nanosec=nanosec)


def sec_to_stamp(seconds: float) -> Time:
    """Time message of a float number of seconds, rounded to the nearest nanosecond."""
    if not math.isfinite(seconds):
        raise MessageError("builtin_interfaces/Time", "sec", f"not a finite time: {seconds!r}")
    return ns_to_stamp(round(seconds * _NS))


def to_stamp(stamp: Time | float | int | None) -> Time:
    """Accept a Time, seconds (float) or None (zero time) where an API takes a stamp."""
    if stamp is None:
        return Time()
    if isinstance(stamp, Time):
        return stamp
    return sec_to_stamp(float(stamp))

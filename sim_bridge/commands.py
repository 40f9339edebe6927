"""Validation of incoming commands (no ROS): joint trajectories and base twists.

A command is either fully accepted or rejected with a `CommandRejected` naming the reason;
nothing partially valid reaches the actuators.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np


class CommandRejected(ValueError):
    """A command the bridge refuses; `category` is the counter it increments."""

    def __init__(self, category: str, message: str) -> None:
        super().__init__(message)
        self.category = category


@dataclass(frozen=True)
class JointLimits:
    """Limits of the position-controlled joints, keyed by joint name (rad or m, rad/s or m/s)."""

    lower: Mapping[str, float]
    upper: Mapping[str, float]
    velocity: Mapping[str, float]


@dataclass(frozen=True)
class TrajectoryPoint:
    positions: Sequence[float]
    velocities: Sequence[float] = ()
    accelerations: Sequence[float] = ()
    time_from_start: float = 0.0  # s


@dataclass(frozen=True)
class Trajectory:
    """A validated trajectory: P points over the k named joints."""

    joint_names: tuple[str, ...]
    times: np.ndarray  # (P,) s from start, strictly increasing, >= 0
    positions: np.ndarray  # (P, k)
    velocities: np.ndarray | None  # (P, k) or None when no point gave them
    accelerations: np.ndarray | None
    start_time: float | None  # sim s; None = start on receipt (header stamp zero)


@dataclass(frozen=True)
class Twist:
    vx: float  # m/s, base frame (REP-103: x forward, y left)
    vy: float
    wz: float  # rad/s, counter-clockwise


@dataclass
class RejectionLog:
    """Counts rejected commands per category and keeps the last reason."""

    counts: Counter = field(default_factory=Counter)
    last_reason: str = ""

    def record(self, err: CommandRejected) -> None:
        self.counts[err.category] += 1
        self.last_reason = str(err)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def _finite(values: Sequence[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def validate_trajectory(
    joint_names: Sequence[str],
    points: Sequence[TrajectoryPoint],
    limits: JointLimits,
    velocity_joints: Sequence[str] = (),
    start_time: float | None = None,
    tolerance: float = 1e-6,
) -> Trajectory:
    """Check a JointTrajectory as ros2_control's JTC would, plus range checks.

    velocity_joints: joints driven by velocity (the base); naming them here is an error.
    Raises CommandRejected; an empty `points` is not an error for JTC (it means stop) and is
    returned as a trajectory with zero points.
    """
    names = tuple(joint_names)
    if not names:
        raise CommandRejected("malformed", "trajectory has no joint_names")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise CommandRejected("malformed", f"trajectory names joints twice: {dup}")
    for name in names:
        if name in velocity_joints:
            raise CommandRejected(
                "velocity_joint", f"joint '{name}' is velocity-driven: command it on /cmd_vel"
            )
        if name not in limits.lower:
            raise CommandRejected("unknown_joint", f"unknown joint '{name}'")
    k = len(names)
    if start_time is not None and not math.isfinite(start_time):
        raise CommandRejected("non_finite", "trajectory header stamp is not finite")
    if not points:
        return Trajectory(names, np.zeros(0), np.zeros((0, k)), None, None, start_time)

    lower = np.array([limits.lower[n] for n in names]) - tolerance
    upper = np.array([limits.upper[n] for n in names]) + tolerance
    vmax = np.array([limits.velocity.get(n, math.inf) for n in names])
    has_vel = any(len(p.velocities) for p in points)
    has_acc = any(len(p.accelerations) for p in points)
    times, pos, vel, acc = [], [], [], []
    for i, p in enumerate(points):
        if len(p.positions) != k:
            raise CommandRejected(
                "malformed", f"point {i}: {len(p.positions)} positions for {k} joints"
            )
        for label, seq, present in (("velocities", p.velocities, has_vel),
                                    ("accelerations", p.accelerations, has_acc)):
            if present and len(seq) != k:
                raise CommandRejected(
                    "malformed", f"point {i}: {len(seq)} {label} for {k} joints"
                    " (give them for every point or none)"
                )
        values = [*p.positions, *p.velocities, *p.accelerations, p.time_from_start]
        if not _finite(values):
            raise CommandRejected("non_finite", f"point {i}: NaN or inf value")
        if p.time_from_start < 0:
            raise CommandRejected("bad_timing", f"point {i}: negative time_from_start")
        if times and p.time_from_start <= times[-1]:
            raise CommandRejected(
                "bad_timing",
                f"point {i}: time_from_start {p.time_from_start:.4f} s is not after "
                f"{times[-1]:.4f} s",
            )
        q = np.asarray(p.positions, dtype=float)
        bad = np.flatnonzero((q < lower) | (q > upper))
        if bad.size:
            j = int(bad[0])
            raise CommandRejected(
                "out_of_range",
                f"point {i}: {names[j]} = {q[j]:.4f} outside "
                f"[{lower[j] + tolerance:.4f}, {upper[j] - tolerance:.4f}]",
            )
        if has_vel:
            v = np.asarray(p.velocities, dtype=float)
            bad = np.flatnonzero(np.abs(v) > vmax + tolerance)
            if bad.size:
                j = int(bad[0])
                raise CommandRejected(
                    "out_of_range",
                    f"point {i}: {names[j]} velocity {v[j]:.4f} exceeds limit {vmax[j]:.4f}",
                )
            vel.append(v)
        if has_acc:
            acc.append(np.asarray(p.accelerations, dtype=float))
        times.append(float(p.time_from_start))
        pos.append(q)
    return Trajectory(
        names,
        np.asarray(times),
        np.asarray(pos),
        np.asarray(vel) if has_vel else None,
        np.asarray(acc) if has_acc else None,
        start_time,
    )


def validate_twist(vx: float, vy: float, wz: float, limits: tuple[float, float, float]) -> Twist:
    """A base twist in the base frame; non-finite or over-limit values are rejected.

    limits: max |vx|, |vy| (m/s) and |wz| (rad/s).
    """
    if not _finite((vx, vy, wz)):
        raise CommandRejected("non_finite", "cmd_vel has a NaN or inf component")
    for label, value, limit in zip(("linear.x", "linear.y", "angular.z"), (vx, vy, wz), limits,
                                   strict=True):
        if abs(value) > limit + 1e-9:
            raise CommandRejected("out_of_range", f"cmd_vel {label} = {value:.3f} exceeds {limit}")
    return Twist(float(vx), float(vy), float(wz))

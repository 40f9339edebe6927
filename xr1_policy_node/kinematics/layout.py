"""Action and state layouts: tables of named slices (robot.yaml), not code.

An action layout says which slice of the policy's action vector means what; the rotation
parametrisation (axis-angle or 6D) is a layout choice that fixes the width of rotation entries.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

ROTATIONS = ("axis_angle", "rot6d")
ROTATION_WIDTH = {"axis_angle": 3, "rot6d": 6}


@dataclass(frozen=True)
class ActionKind:
    """What an action-layout entry of one kind holds, and what it must name."""

    width: int | None  # None: ee_delta_rot's is the rotation's (3 or 6); unused: any width
    needs: str | None  # "arm" or "joint": the LayoutEntry field an entry of this kind must set
    meaning: str


# The one table of action kinds: the model config (model/config.py) accepts exactly these and
# the codec (codec.py) decodes and encodes each of them (tests/kinematics/test_action_kinds.py).
ACTION_KINDS: dict[str, ActionKind] = {
    "ee_delta_pos": ActionKind(3, "arm", "EE position in the reference EE frame [m]"),
    "ee_delta_rot": ActionKind(None, "arm", "EE rotation from the reference (axis-angle or 6D)"),
    "gripper_abs": ActionKind(1, "joint", "finger opening [m]"),
    "gripper_delta": ActionKind(1, "joint", "finger opening change from the reference [m]"),
    "base_vel": ActionKind(3, None, "base twist vx, vy, wz in the base frame [m/s, rad/s]"),
    "joint_delta": ActionKind(1, "joint", "joint position change from the reference"),
    "joint_abs": ActionKind(1, "joint", "joint position"),
    # slots of a shared layout this robot lacks (e.g. the release's 60-dim vector): the codec
    # takes them masked only
    "unused": ActionKind(None, None, "nothing this robot has"),
}
# Fixed widths per action kind (None: see ActionKind.width), the older name of the table.
ACTION_KIND_WIDTH: dict[str, int | None] = {k: v.width for k, v in ACTION_KINDS.items()}
# joint_pos: one per joint; zero: padding of any width, always 0.
STATE_KIND_WIDTH = {"ee_pos": 3, "ee_rot6d": 6, "ee_axis_angle": 3, "joint_pos": None, "zero": None}


class LayoutError(ValueError):
    """A layout table that is not consistent (gaps, overlaps, wrong widths, unknown kinds)."""


@dataclass(frozen=True)
class LayoutEntry:
    """One row of the action layout: `name` covers [start, stop) of the action vector.

    The one entry type of the robot description's layout (the codec) and the model config's
    (XR1Config.action_layout). kind: one of ACTION_KINDS. arm: "left"/"right" for ee_* kinds;
    joint: the joint of gripper_* / joint_* kinds (the robot description sets them; the model
    config needs neither). masked: ignored by decode and by the loss.
    """

    name: str
    start: int  # first index in the action vector
    stop: int  # one past the last index
    kind: str
    arm: str | None = None
    joint: str | None = None
    masked: bool = False

    def __post_init__(self) -> None:
        if not self.name:
            raise LayoutError("action_layout: entry with an empty name")
        if not (0 <= self.start < self.stop):
            raise LayoutError(f"action_layout[{self.name}]: bad slice {self.start}:{self.stop}")
        kind = ACTION_KINDS.get(self.kind)
        if kind is None:
            raise LayoutError(
                f"action_layout[{self.name}]: kind {self.kind!r} not in {sorted(ACTION_KINDS)}")
        if kind.width is not None and self.width != kind.width:
            raise LayoutError(f"action_layout[{self.name}]: slice [{self.start}, {self.stop}) is "
                              f"{self.width} wide, kind {self.kind} needs {kind.width}")

    @property
    def width(self) -> int:
        return self.stop - self.start

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


@dataclass(frozen=True)
class ActionLayout:
    """The action table: version, rotation parametrisation and the entries in slice order."""

    version: int
    rotation: str
    entries: tuple[LayoutEntry, ...]

    def __post_init__(self) -> None:
        if self.rotation not in ROTATIONS:
            raise LayoutError(f"rotation {self.rotation!r}: expected one of {ROTATIONS}")
        names = [e.name for e in self.entries]
        if len(set(names)) != len(names):
            raise LayoutError(f"duplicate entry names in {names}")
        pos = 0
        for e in self.entries:  # each entry checked its kind and fixed width itself
            want = (e.width if e.kind == "unused" else
                    ACTION_KIND_WIDTH[e.kind] or ROTATION_WIDTH[self.rotation])
            if e.kind == "unused" and not e.masked:
                raise LayoutError(f"entry {e.name!r}: kind unused must be masked")
            if e.width != want:
                raise LayoutError(f"entry {e.name!r}: slice [{e.start}, {e.stop}) is {e.width} wide,"
                                  f" kind {e.kind} with rotation {self.rotation} needs {want}")
            if e.start != pos:
                raise LayoutError(f"entry {e.name!r}: starts at {e.start}, expected {pos} "
                                  "(entries must be contiguous, in order, from 0)")
            needs = ACTION_KINDS[e.kind].needs
            if needs is not None and getattr(e, needs) is None:
                raise LayoutError(f"entry {e.name!r}: kind {e.kind} needs `{needs}`")
            pos = e.stop

    @property
    def dim(self) -> int:
        return self.entries[-1].stop if self.entries else 0

    def entry(self, name: str) -> LayoutEntry:
        for e in self.entries:
            if e.name == name:
                return e
        raise KeyError(f"no action layout entry {name!r}; have {[e.name for e in self.entries]}")

    def find(self, kind: str, arm: str | None = None) -> LayoutEntry | None:
        """The first entry of `kind` (for `arm`, if given), or None."""
        for e in self.entries:
            if e.kind == kind and (arm is None or e.arm == arm):
                return e
        return None

    def masked_dims(self) -> np.ndarray:
        """(D,) bool: True where the dimension is masked (ignored)."""
        m = np.zeros(self.dim, dtype=bool)
        for e in self.entries:
            m[e.slice] = e.masked
        return m

    def with_rotation(self, rotation: str) -> ActionLayout:
        """The same table with another rotation parametrisation (slices re-laid out)."""
        if rotation not in ROTATIONS:
            raise LayoutError(f"rotation {rotation!r}: expected one of {ROTATIONS}")
        entries, pos = [], 0
        for e in self.entries:
            w = e.width if e.kind == "unused" else ACTION_KIND_WIDTH[e.kind] or ROTATION_WIDTH[rotation]
            entries.append(dataclasses.replace(e, start=pos, stop=pos + w))
            pos += w
        return ActionLayout(self.version, rotation, tuple(entries))

    def with_masked(self, *names: str, masked: bool = True) -> ActionLayout:
        """The same table with the named entries (un)masked."""
        for n in names:
            self.entry(n)
        entries = tuple(dataclasses.replace(e, masked=masked) if e.name in names else e
                        for e in self.entries)
        return ActionLayout(self.version, self.rotation, entries)


@dataclass(frozen=True)
class StateEntry:
    """One row of the state layout. arm: for ee_* kinds; joints: for joint_pos."""

    name: str
    start: int
    stop: int
    kind: str
    arm: str | None = None
    joints: tuple[str, ...] = ()

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


@dataclass(frozen=True)
class StateLayout:
    """The policy's state vector: entries in slice order, contiguous from 0."""

    version: int
    entries: tuple[StateEntry, ...]

    def __post_init__(self) -> None:
        pos = 0
        for e in self.entries:
            if e.kind not in STATE_KIND_WIDTH:
                raise LayoutError(f"state entry {e.name!r}: unknown kind {e.kind!r}, expected one "
                                  f"of {sorted(STATE_KIND_WIDTH)}")
            want = (e.stop - e.start if e.kind == "zero" and e.stop > e.start
                    else STATE_KIND_WIDTH[e.kind] or len(e.joints))
            if e.stop - e.start != want or e.start != pos:
                raise LayoutError(f"state entry {e.name!r}: slice [{e.start}, {e.stop}) must start "
                                  f"at {pos} and be {want} wide for kind {e.kind}")
            if e.kind.startswith("ee_") and e.arm is None:
                raise LayoutError(f"state entry {e.name!r}: kind {e.kind} needs `arm`")
            pos = e.stop

    @property
    def dim(self) -> int:
        return self.entries[-1].stop if self.entries else 0

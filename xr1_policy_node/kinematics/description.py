"""RobotDescription: robot.yaml + the MJCF it names, loaded and cross-checked once.

Every error names the file, the key and what is wrong, so a broken robot file fails at load
time, not in the control loop.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .layout import ActionLayout, LayoutEntry, LayoutError, StateEntry, StateLayout


class DescriptionError(ValueError):
    """robot.yaml / robot.xml are missing, malformed or inconsistent with each other."""


def _ro(a: Any, dtype: Any = float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class JointLimits:
    """Limits in `names` order. Unbounded positions are -inf / +inf. All others > 0."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray

    def select(self, names: tuple[str, ...] | list[str]) -> JointLimits:
        idx = [self.names.index(n) for n in names]
        return JointLimits(tuple(names), _ro(self.lower[idx]), _ro(self.upper[idx]),
                           _ro(self.vel[idx]), _ro(self.acc[idx]), _ro(self.jerk[idx]))


@dataclass(frozen=True)
class ArmSpec:
    """One arm. ee_transform: 4x4 X from the MJCF site frame to the unified EE frame."""

    name: str
    joints: tuple[str, ...]
    gripper: str
    ee_site: str
    ee_transform: np.ndarray
    wrist_camera: str


@dataclass(frozen=True)
class IKSpec:
    max_iterations: int = 20
    tol_pos: float = 1e-5
    tol_rot: float = 1e-4
    damping: float = 1e-6
    posture_weight: float = 1e-3
    converged_pos: float = 1e-4
    converged_rot: float = 1e-3


@dataclass(frozen=True)
class SafetySpec:
    max_ee_step_pos: float = 0.05
    max_ee_step_rot: float = 0.35
    workspace_min: np.ndarray = field(default_factory=lambda: _ro([-np.inf] * 3))
    workspace_max: np.ndarray = field(default_factory=lambda: _ro([np.inf] * 3))
    base_vel: np.ndarray = field(default_factory=lambda: _ro([0.5, 0.5, 1.0]))


@dataclass(frozen=True)
class ControlSpec:
    rate_hz: float = 100.0
    chunk_dt: float = 1.0 / 30.0


@dataclass(frozen=True)
class RobotDescription:
    """Everything about one robot that the kinematics, runtime and sim need."""

    name: str
    yaml_path: Path
    mjcf_path: Path
    joint_order: tuple[str, ...]
    groups: dict[str, tuple[str, ...]]
    limits: JointLimits
    arms: dict[str, ArmSpec]
    base_joints: tuple[str, ...]
    mimic_joints: dict[str, tuple[str, float]]
    cameras: dict[str, tuple[str, str]]  # key -> (MJCF camera name, image frame_id)
    home: np.ndarray  # (n,) in joint_order
    control: ControlSpec
    ik: IKSpec
    safety: SafetySpec
    action_layout: ActionLayout
    state_layout: StateLayout

    @property
    def n(self) -> int:
        return len(self.joint_order)

    def index(self, joint: str) -> int:
        try:
            return self.joint_order.index(joint)
        except ValueError:
            raise KeyError(f"joint {joint!r} is not in joint_order of {self.name}") from None

    def indices(self, joints: tuple[str, ...] | list[str]) -> np.ndarray:
        return np.array([self.index(j) for j in joints], dtype=int)

    @property
    def position_joints(self) -> tuple[str, ...]:
        """The position-controlled joints (all but the velocity-driven base), in joint_order."""
        return tuple(j for j in self.joint_order if j not in self.base_joints)

    def with_action_layout(self, layout: ActionLayout) -> RobotDescription:
        """The same robot with another action layout (e.g. rot6d, or masked entries)."""
        _check_layout_refs(layout, self.arms, self.joint_order, str(self.yaml_path))
        return dataclasses.replace(self, action_layout=layout)

    @classmethod
    def load(cls, path: str | Path) -> RobotDescription:
        """Load robot.yaml and cross-check it against the MJCF it names."""
        return _load(Path(path))


# ---------------------------------------------------------------------------------------------
def _need(d: dict, key: str, where: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise DescriptionError(f"{where}: missing key {key!r}")
    return d[key]


def _transform(spec: dict, where: str) -> np.ndarray:
    xyz = np.asarray(spec.get("xyz", [0, 0, 0]), dtype=float)
    q = np.asarray(spec.get("quat_wxyz", [1, 0, 0, 0]), dtype=float)
    if xyz.shape != (3,) or q.shape != (4,) or not np.isfinite(np.r_[xyz, q]).all():
        raise DescriptionError(f"{where}: xyz must be 3 finite numbers and quat_wxyz 4")
    nq = np.linalg.norm(q)
    if abs(nq - 1.0) > 1e-6:
        raise DescriptionError(f"{where}: quat_wxyz {q.tolist()} is not unit (norm {nq:.6f})")
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, xyz
    return _ro(T)


def _check_layout_refs(layout: ActionLayout, arms: dict, joints: tuple[str, ...],
                       where: str) -> None:
    for e in layout.entries:
        if e.arm is not None and e.arm not in arms:
            raise DescriptionError(f"{where}: action_layout entry {e.name!r}: unknown arm {e.arm!r}")
        if e.joint is not None and e.joint not in joints:
            raise DescriptionError(f"{where}: action_layout entry {e.name!r}: joint {e.joint!r} "
                                   "is not in joint_order")


def _with_base(raw: dict, path: Path, where: str) -> dict:
    """`extends: other.yaml` (relative to this file): its keys, with this file's replacing them
    whole (one level: the robot stays in one file, a variant only states what differs)."""
    if "extends" not in raw:
        return raw
    base_path = (path.parent / str(raw["extends"])).resolve()
    if not base_path.is_file():
        raise DescriptionError(f"{where}: extends: {base_path} not found")
    base = _read_yaml(base_path)
    if not isinstance(base, dict) or "extends" in base:
        raise DescriptionError(f"{where}: extends {base_path}: must be a mapping that extends nothing")
    return {**base, **{k: v for k, v in raw.items() if k != "extends"}}


def _read_yaml(path: Path) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise DescriptionError(f"{path}: not valid YAML: {exc}") from exc


def _load(path: Path) -> RobotDescription:
    if not path.is_file():
        raise DescriptionError(f"{path}: robot description file not found")
    raw = _read_yaml(path)
    where = str(path)
    if not isinstance(raw, dict):
        raise DescriptionError(f"{where}: expected a mapping at the top level")
    raw = _with_base(raw, path, where)

    mjcf_path = (path.parent / str(_need(raw, "mjcf", where))).resolve()
    if not mjcf_path.is_file():
        raise DescriptionError(f"{where}: mjcf: {mjcf_path} not found")
    joint_order = tuple(_need(raw, "joint_order", where))
    if len(set(joint_order)) != len(joint_order):
        raise DescriptionError(f"{where}: joint_order has duplicates")

    groups_raw = _need(raw, "groups", where)
    groups: dict[str, tuple[str, ...]] = {}
    for g, js in groups_raw.items():
        for j in js:
            if j not in joint_order:
                raise DescriptionError(f"{where}: groups.{g}: joint {j!r} is not in joint_order")
        groups[g] = tuple(js)

    def group_or_list(v: Any, key: str) -> tuple[str, ...]:
        if isinstance(v, str):
            if v not in groups:
                raise DescriptionError(f"{where}: {key}: unknown group {v!r}")
            return groups[v]
        out = tuple(v)
        for j in out:
            if j not in joint_order:
                raise DescriptionError(f"{where}: {key}: joint {j!r} is not in joint_order")
        return out

    lim_raw = _need(raw, "limits", where)
    missing = [j for j in joint_order if j not in lim_raw]
    extra = [j for j in lim_raw if j not in joint_order]
    if missing or extra:
        raise DescriptionError(f"{where}: limits: missing joints {missing}, unknown joints {extra}")
    lo, hi, vel, acc, jerk = [], [], [], [], []
    for j in joint_order:
        e = lim_raw[j]
        key = f"limits.{j}"
        pos = e.get("pos")
        if pos is None:
            lo.append(-np.inf)
            hi.append(np.inf)
        else:
            if len(pos) != 2 or not pos[0] < pos[1]:
                raise DescriptionError(f"{where}: {key}.pos must be [lower, upper] with lower < upper")
            lo.append(float(pos[0]))
            hi.append(float(pos[1]))
        for name, dst in (("vel", vel), ("acc", acc), ("jerk", jerk)):
            v = _need(e, name, f"{where}: {key}")
            if not isinstance(v, int | float) or not v > 0 or not np.isfinite(v):
                raise DescriptionError(f"{where}: {key}.{name} must be a positive number, got {v!r}")
            dst.append(float(v))
    limits = JointLimits(joint_order, _ro(lo), _ro(hi), _ro(vel), _ro(acc), _ro(jerk))

    arms: dict[str, ArmSpec] = {}
    for a, spec in _need(raw, "arms", where).items():
        key = f"arms.{a}"
        arms[a] = ArmSpec(
            name=a,
            joints=group_or_list(_need(spec, "joints", f"{where}: {key}"), f"{key}.joints"),
            gripper=str(_need(spec, "gripper", f"{where}: {key}")),
            ee_site=str(_need(spec, "ee_site", f"{where}: {key}")),
            ee_transform=_transform(spec.get("ee_transform", {}), f"{where}: {key}.ee_transform"),
            wrist_camera=str(spec.get("wrist_camera", "")),
        )
        if arms[a].gripper not in joint_order:
            raise DescriptionError(f"{where}: {key}.gripper {arms[a].gripper!r} not in joint_order")

    base = raw.get("base", {}) or {}
    base_joints = group_or_list(base.get("joints", []), "base.joints")
    mimic = {m: (str(v["joint"]), float(v.get("multiplier", 1.0)))
             for m, v in (raw.get("mimic_joints") or {}).items()}
    cameras = {k: (str(v["name"]), str(v["frame_id"])) for k, v in (raw.get("cameras") or {}).items()}

    home = np.zeros(len(joint_order))
    for j, v in (raw.get("home") or {}).items():
        if j not in joint_order:
            raise DescriptionError(f"{where}: home: joint {j!r} is not in joint_order")
        i = joint_order.index(j)
        if not lo[i] <= float(v) <= hi[i]:
            raise DescriptionError(f"{where}: home.{j} = {v} outside limits [{lo[i]}, {hi[i]}]")
        home[i] = float(v)
    for i, j in enumerate(joint_order):  # joints not listed start at 0, which must be legal
        if not lo[i] <= home[i] <= hi[i]:
            raise DescriptionError(f"{where}: home.{j} missing and 0 is outside its limits")

    control = ControlSpec(**(raw.get("control") or {}))
    ik = IKSpec(**(raw.get("ik") or {}))
    s = dict(raw.get("safety") or {})
    ws = s.pop("workspace", None) or {}
    safety = SafetySpec(
        max_ee_step_pos=float(s.pop("max_ee_step_pos", 0.05)),
        max_ee_step_rot=float(s.pop("max_ee_step_rot", 0.35)),
        workspace_min=_ro(ws.get("min", [-np.inf] * 3)),
        workspace_max=_ro(ws.get("max", [np.inf] * 3)),
        base_vel=_ro(s.pop("base_vel", [0.5, 0.5, 1.0])),
    )
    if s:
        raise DescriptionError(f"{where}: safety: unknown keys {sorted(s)}")

    try:
        action_layout = _action_layout(_need(raw, "action_layout", where))
        state_layout = _state_layout(_need(raw, "state_layout", where), group_or_list)
    except (LayoutError, KeyError, TypeError) as exc:
        raise DescriptionError(f"{where}: {exc}") from exc
    _check_layout_refs(action_layout, arms, joint_order, where)

    desc = RobotDescription(
        name=str(raw.get("name", path.parent.name)), yaml_path=path.resolve(),
        mjcf_path=mjcf_path, joint_order=joint_order, groups=groups, limits=limits, arms=arms,
        base_joints=base_joints, mimic_joints=mimic, cameras=cameras, home=_ro(home),
        control=control, ik=ik, safety=safety, action_layout=action_layout,
        state_layout=state_layout)
    _check_against_mjcf(desc)
    return desc


def _action_layout(raw: dict) -> ActionLayout:
    entries = []
    for e in raw["entries"]:
        start, stop = e["slice"]
        entries.append(LayoutEntry(name=e["name"], start=int(start), stop=int(stop),
                                   kind=e["kind"], arm=e.get("arm"), joint=e.get("joint"),
                                   masked=bool(e.get("masked", False))))
    return ActionLayout(int(raw.get("version", 1)), raw.get("rotation", "axis_angle"),
                        tuple(entries))


def _state_layout(raw: dict, group_or_list: Any) -> StateLayout:
    entries = []
    for e in raw["entries"]:
        start, stop = e["slice"]
        joints = group_or_list(e["joints"], f"state_layout.{e['name']}.joints") \
            if "joints" in e else ()
        entries.append(StateEntry(name=e["name"], start=int(start), stop=int(stop),
                                  kind=e["kind"], arm=e.get("arm"), joints=joints))
    return StateLayout(int(raw.get("version", 1)), tuple(entries))


def _check_against_mjcf(desc: RobotDescription) -> None:
    """Names and ranges in the YAML must exist in / fit inside the MJCF."""
    import mujoco  # local: only the loader needs it

    where = f"{desc.yaml_path} vs {desc.mjcf_path}"
    try:
        m = mujoco.MjModel.from_xml_path(str(desc.mjcf_path))
    except ValueError as exc:
        raise DescriptionError(f"{desc.mjcf_path}: MuJoCo cannot compile it: {exc}") from exc

    def has(obj: int, name: str) -> bool:
        return mujoco.mj_name2id(m, obj, name) >= 0

    for i, j in enumerate(desc.joint_order):
        if not has(mujoco.mjtObj.mjOBJ_JOINT, j):
            raise DescriptionError(f"{where}: joint {j!r} of joint_order not in the MJCF")
        if not has(mujoco.mjtObj.mjOBJ_ACTUATOR, j):
            raise DescriptionError(f"{where}: no actuator named like joint {j!r}")
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        if m.jnt_limited[jid]:
            r = m.jnt_range[jid]
            if desc.limits.lower[i] < r[0] - 1e-12 or desc.limits.upper[i] > r[1] + 1e-12:
                raise DescriptionError(f"{where}: limits.{j}.pos [{desc.limits.lower[i]}, "
                                       f"{desc.limits.upper[i]}] outside the MJCF range {r.tolist()}")
    for mj in desc.mimic_joints:
        if not has(mujoco.mjtObj.mjOBJ_JOINT, mj):
            raise DescriptionError(f"{where}: mimic joint {mj!r} not in the MJCF")
    for a in desc.arms.values():
        if not has(mujoco.mjtObj.mjOBJ_SITE, a.ee_site):
            raise DescriptionError(f"{where}: arms.{a.name}.ee_site {a.ee_site!r} not in the MJCF")
        if a.wrist_camera and not has(mujoco.mjtObj.mjOBJ_CAMERA, a.wrist_camera):
            raise DescriptionError(f"{where}: arms.{a.name}.wrist_camera {a.wrist_camera!r} "
                                   "not in the MJCF")
    for k, (cam, _) in desc.cameras.items():
        if not has(mujoco.mjtObj.mjOBJ_CAMERA, cam):
            raise DescriptionError(f"{where}: cameras.{k}: camera {cam!r} not in the MJCF")

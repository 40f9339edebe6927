"""The transform tree of a URDF, as robot_state_publisher computes it (no ROS).

`TfTree(urdf_xml)` parses the joints; `moving(positions)` gives parent -> child transforms of
the revolute / continuous / prismatic joints for a joint-name -> position mapping (mimic joints
follow their source), `fixed()` those of the fixed joints (/tf_static). Joints the URDF lacks
(the planar base) are ignored, joints a message lacks are left out, as robot_state_publisher
does. Transforms are (translation (3,), quaternion (x, y, z, w)), the layout of
geometry_msgs/Transform.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from xr1_policy_node.kinematics.urdf import parse_urdf, rpy_to_matrix


def matrix_to_quat_xyzw(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = np.array([(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s,
                      (r[1, 0] - r[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def quat_xyzw_to_matrix(q: Sequence[float]) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def homogeneous(translation: Sequence[float], quat_xyzw: Sequence[float]) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = quat_xyzw_to_matrix(quat_xyzw)
    t[:3, 3] = translation
    return t


def _quat_mul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    """Hamilton product of two (x, y, z, w) quaternions, in plain floats: it runs for every
    moving joint at the joint-state rate, where numpy's per-call overhead dominated."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


@dataclass(frozen=True)
class Edge:
    """One transform of the tree: parent -> child, (translation, quaternion x, y, z, w)."""

    parent: str
    child: str
    translation: Sequence[float]
    rotation: Sequence[float]


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    quat: tuple[float, float, float, float]  # of the origin, x y z w
    axis: tuple[float, float, float]  # unit, in the child frame
    slide: tuple[float, float, float]  # a prismatic joint's axis in the parent frame
    mimic: tuple[str, float, float] | None  # (source, multiplier, offset)


class TfTree:
    """The joints of a URDF and their transforms; see the module docstring."""

    def __init__(self, urdf_xml: str) -> None:
        try:
            robot = parse_urdf(urdf_xml)
        except ValueError as err:
            raise ValueError(f"robot_description: {err}") from None
        self.links = [link.get("name") for link in robot.findall("link")]
        self.joints: list[_Joint] = []
        for j in robot.findall("joint"):
            origin = j.find("origin")
            xyz = [0.0] * 3 if origin is None else [float(v) for v in origin.get("xyz", "0 0 0").split()]
            rpy = [0.0] * 3 if origin is None else [float(v) for v in origin.get("rpy", "0 0 0").split()]
            axis = j.find("axis")
            ax = np.array([1.0, 0, 0] if axis is None else [float(v) for v in axis.get("xyz").split()])
            ax /= np.linalg.norm(ax)
            rot = rpy_to_matrix(rpy)
            mimic = j.find("mimic")
            self.joints.append(_Joint(
                j.get("name"), j.get("type"), j.find("parent").get("link"),
                j.find("child").get("link"), tuple(xyz), tuple(matrix_to_quat_xyzw(rot).tolist()),
                tuple(ax.tolist()), tuple((rot @ ax).tolist()),
                None if mimic is None else (mimic.get("joint"), float(mimic.get("multiplier", 1)),
                                            float(mimic.get("offset", 0)))))
        children = [j.child for j in self.joints]
        roots = sorted(set(self.links) - set(children))
        if len(roots) != 1 or len(set(children)) != len(children):
            raise ValueError(f"robot_description is not a tree (roots {roots})")
        self.root = roots[0]
        self._fixed = [j for j in self.joints if j.kind == "fixed"]
        self._moving = [j for j in self.joints if j.kind != "fixed"]
        unknown = sorted({j.kind for j in self._moving} - {"revolute", "continuous", "prismatic"})
        if unknown:
            raise ValueError(f"robot_description: unsupported joint types {unknown}")

    @property
    def moving_joints(self) -> tuple[str, ...]:
        return tuple(j.name for j in self._moving)

    def fixed(self) -> list[Edge]:
        return [Edge(j.parent, j.child, j.xyz, j.quat) for j in self._fixed]

    def moving(self, positions: Mapping[str, float]) -> list[Edge]:
        out = []
        for j in self._moving:
            if j.mimic is not None:
                src, k, offset = j.mimic
                if src not in positions:
                    continue
                q = k * positions[src] + offset
            elif j.name in positions:
                q = positions[j.name]
            else:
                continue
            if j.kind == "prismatic":
                x, y, z = j.xyz
                sx, sy, sz = j.slide
                out.append(Edge(j.parent, j.child, (x + q * sx, y + q * sy, z + q * sz), j.quat))
            else:
                s, c = math.sin(0.5 * q), math.cos(0.5 * q)
                ux, uy, uz = j.axis
                out.append(Edge(j.parent, j.child, j.xyz,
                                _quat_mul(j.quat, (s * ux, s * uy, s * uz, c))))
        return out


def chain(edges: Sequence[Edge], target: str, source: str) -> np.ndarray:
    """4x4 pose of frame `source` in frame `target`, where `target` is an ancestor of `source`
    in the edges (what tf2's lookupTransform(target, source) returns, for a tree)."""
    up = {e.child: e for e in edges}
    pose = np.eye(4)
    frame = source
    while frame != target:
        if frame not in up:
            raise KeyError(f"no transform chain from {target!r} to {source!r} (stuck at {frame!r})")
        e = up[frame]
        pose = homogeneous(e.translation, e.rotation) @ pose
        frame = e.parent
    return pose


def edges_of(msg) -> list[Edge]:
    """The edges of a tf2_msgs/TFMessage (or anything with .transforms of TransformStamped),
    for `chain` to compose: how tools and tests read /tf back."""
    return [Edge(t.header.frame_id, t.child_frame_id,
                 (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z),
                 (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
                  t.transform.rotation.w)) for t in msg.transforms]

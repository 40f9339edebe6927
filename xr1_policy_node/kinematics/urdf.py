"""URDF of the robot, generated from its compiled MJCF (one description, no second copy).

`mjcf_to_urdf(model, velocity_limits=...)` walks MuJoCo's compiled model below `root_body`:
  - every body is a link (with its inertial and simple-shape visuals/collisions: box, sphere,
    cylinder; a capsule is a cylinder plus two spheres, as URDF has no capsule);
  - a body's one hinge or slide joint is a revolute / continuous / prismatic URDF joint with
    the MJCF axis and range, the actuator's force range as effort and the given velocity limit;
    a body without a joint hangs on a fixed joint;
  - a joint equality `q1 = c0 + c1 q2` (the second gripper finger) is a `<mimic>`;
  - sites are fixed child links (the EE frames), and each camera is a link `<camera>` in the
    REP-103 body convention (x forward, y left, z up) with a child `<camera>_optical_frame`
    (z forward, x right, y down), the frame_id of its images.
The root body's own joints (the planar base x, y, yaw) are not in the URDF: they are the
odometry, REP-105's odom -> base_link, published by the base controller (here the sim bridge).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import mujoco
import numpy as np

OPTICAL_SUFFIX = "_optical_frame"
# MuJoCo camera axes (OpenGL: x right, y up, looking along -z) -> REP-103 body axes of the
# camera link: x forward = -z_gl, y left = -x_gl, z up = y_gl (columns: link axes in GL).
GL_FROM_CAMERA_LINK = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
# The optical frame in its camera link, as every ROS camera driver writes it.
OPTICAL_RPY = (-math.pi / 2, 0.0, -math.pi / 2)


class UrdfError(ValueError):
    """The MJCF has something this generator cannot express in URDF."""


def parse_urdf(text: str) -> ET.Element:
    """The <robot> element of a URDF's text; ValueError naming why it is not one."""
    try:
        robot = ET.fromstring(text)
    except ET.ParseError as err:
        raise ValueError(f"not XML ({err})") from None
    if robot.tag != "robot":
        raise ValueError(f"the root element is <{robot.tag}>, not <robot>")
    return robot


def _num(x: float) -> str:
    x = float(x)
    return "0" if abs(x) < 1e-12 else repr(x)


def _vec(v) -> str:  # noqa: ANN001
    return " ".join(_num(x) for x in v)


def quat_to_matrix(quat_wxyz) -> np.ndarray:  # noqa: ANN001
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, dtype=np.float64))
    return mat.reshape(3, 3)


def matrix_to_rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy (fixed axes X, then Y, then Z: R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if math.hypot(r[0, 0], r[1, 0]) < 1e-9:  # gimbal lock: put it all in roll
        return math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0
    return math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])


def rpy_to_matrix(rpy) -> np.ndarray:  # noqa: ANN001
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(parent: ET.Element, pos, rot: np.ndarray) -> None:  # noqa: ANN001
    ET.SubElement(parent, "origin", xyz=_vec(pos), rpy=_vec(matrix_to_rpy(rot)))


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int, what: str) -> str:
    name = mujoco.mj_id2name(model, obj, i)
    if not name:
        raise UrdfError(f"unnamed {what} #{i}: every {what} below the root needs a name")
    return name


class _Builder:
    def __init__(self, model: mujoco.MjModel, root: int, velocity_limits: Mapping[str, float],
                 robot_name: str) -> None:
        self.m = model
        self.vel = velocity_limits
        self.robot = ET.Element("robot", name=robot_name)
        self.materials: dict[tuple, str] = {}
        self.names: set[str] = set()
        self.mimic = self._mimics()
        bodies = [root] + [b for b in range(model.nbody) if self._below(b, root)]
        self.bodies = set(bodies)
        for b in bodies:
            self._link(b)
            if b != root:
                self._joint(b)
        for s in range(model.nsite):
            if model.site_bodyid[s] in self.bodies:
                self._site(s)
        for c in range(model.ncam):
            if model.cam_bodyid[c] in self.bodies:
                self._camera(c)

    def _below(self, b: int, root: int) -> bool:
        while b > 0:
            b = int(self.m.body_parentid[b])
            if b == root:
                return True
        return False

    def _mimics(self) -> dict[int, tuple[int, float, float]]:
        """joint id -> (source joint id, multiplier, offset) from joint equalities."""
        m, out = self.m, {}
        for e in range(m.neq):
            if m.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or m.eq_obj2id[e] < 0:
                continue
            c = m.eq_data[e, :5]
            if np.any(np.abs(c[2:]) > 0):
                raise UrdfError(f"joint equality #{e}: polycoef {c.tolist()} is not linear "
                                "(URDF mimic is q1 = multiplier * q2 + offset)")
            out[int(m.eq_obj1id[e])] = (int(m.eq_obj2id[e]), float(c[1]), float(c[0]))
        return out

    def _unique(self, name: str) -> str:
        if name in self.names:
            raise UrdfError(f"two URDF links would be named {name!r}")
        self.names.add(name)
        return name

    def _material(self, rgba) -> str:  # noqa: ANN001
        key = tuple(round(float(x), 4) for x in rgba)
        if key not in self.materials:
            name = "rgba_" + "_".join(f"{x:g}" for x in key)
            self.materials[key] = name
            mat = ET.Element("material", name=name)
            ET.SubElement(mat, "color", rgba=_vec(key))
            self.robot.insert(len(self.materials) - 1, mat)
        return self.materials[key]

    def _shapes(self, g: int) -> list[tuple[np.ndarray, ET.Element]]:
        """(position in the body, geometry element) of one geom; [] for unsupported shapes."""
        m = self.m
        size, pos = m.geom_size[g], m.geom_pos[g]
        rot = quat_to_matrix(m.geom_quat[g])
        t = mujoco.mjtGeom(int(m.geom_type[g]))
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            return [(pos, ET.Element("box", size=_vec(2 * size)))]
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            return [(pos, ET.Element("sphere", radius=_num(size[0])))]
        if t in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
            out = [(pos, ET.Element("cylinder", radius=_num(size[0]), length=_num(2 * size[1])))]
            if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
                for sign in (-1.0, 1.0):
                    out.append((pos + sign * size[1] * rot[:, 2],
                                ET.Element("sphere", radius=_num(size[0]))))
            return out
        return []  # planes, meshes, ellipsoids, hfields: not drawn in the URDF

    def _link(self, b: int) -> None:
        m = self.m
        link = ET.SubElement(self.robot, "link", name=self._unique(_name(m, mujoco.mjtObj.mjOBJ_BODY, b, "body")))
        if m.body_mass[b] > 0:
            inertial = ET.SubElement(link, "inertial")
            _origin(inertial, m.body_ipos[b], quat_to_matrix(m.body_iquat[b]))
            ET.SubElement(inertial, "mass", value=_num(m.body_mass[b]))
            i = m.body_inertia[b]
            ET.SubElement(inertial, "inertia", ixx=_num(i[0]), ixy="0", ixz="0", iyy=_num(i[1]),
                          iyz="0", izz=_num(i[2]))
        for g in np.flatnonzero(m.geom_bodyid == b):
            rot = quat_to_matrix(m.geom_quat[g])
            rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
            collides = m.geom_contype[g] != 0 or m.geom_conaffinity[g] != 0
            for pos, shape in self._shapes(g):
                visual = ET.SubElement(link, "visual")
                _origin(visual, pos, rot)
                ET.SubElement(visual, "geometry").append(shape)
                ET.SubElement(visual, "material", name=self._material(rgba))
                if collides:
                    col = ET.SubElement(link, "collision")
                    _origin(col, pos, rot)
                    ET.SubElement(col, "geometry").append(ET.fromstring(ET.tostring(shape)))

    def _joint(self, b: int) -> None:
        m = self.m
        child = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        parent = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.body_parentid[b]))
        njnt = int(m.body_jntnum[b])
        if njnt > 1:
            raise UrdfError(f"body {child!r} has {njnt} joints; URDF (and Pinocchio) need one per body")
        pose = (m.body_pos[b], quat_to_matrix(m.body_quat[b]))
        if njnt == 0:
            joint = ET.SubElement(self.robot, "joint", name=f"{child}_fixed", type="fixed")
            _origin(joint, *pose)
            ET.SubElement(joint, "parent", link=parent)
            ET.SubElement(joint, "child", link=child)
            return
        j = int(m.body_jntadr[b])
        name = _name(m, mujoco.mjtObj.mjOBJ_JOINT, j, "joint")
        if np.any(np.abs(m.jnt_pos[j]) > 1e-12):
            raise UrdfError(f"joint {name!r}: pos {m.jnt_pos[j].tolist()} is not the body origin "
                            "(URDF joints sit at their child link's origin)")
        jtype = mujoco.mjtJoint(int(m.jnt_type[j]))
        limited = bool(m.jnt_limited[j])
        if jtype == mujoco.mjtJoint.mjJNT_HINGE:
            kind = "revolute" if limited else "continuous"
        elif jtype == mujoco.mjtJoint.mjJNT_SLIDE:
            if not limited:
                raise UrdfError(f"slide joint {name!r} has no range (a URDF prismatic needs one)")
            kind = "prismatic"
        else:
            raise UrdfError(f"joint {name!r}: only hinge and slide joints map onto URDF")
        joint = ET.SubElement(self.robot, "joint", name=name, type=kind)
        _origin(joint, *pose)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)
        ET.SubElement(joint, "axis", xyz=_vec(m.jnt_axis[j]))
        velocity = self._velocity(j, name)
        attrs = {"effort": _num(self._effort(j)), "velocity": _num(velocity)}
        if limited:
            attrs.update(lower=_num(m.jnt_range[j, 0]), upper=_num(m.jnt_range[j, 1]))
        ET.SubElement(joint, "limit", **attrs)
        if j in self.mimic:
            src, k, offset = self.mimic[j]
            ET.SubElement(joint, "mimic", joint=mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, src),
                          multiplier=_num(k), offset=_num(offset))

    def _velocity(self, j: int, name: str) -> float:
        if name in self.vel:
            return float(self.vel[name])
        if j in self.mimic:  # a mimic moves at multiplier x its source
            src, k, _ = self.mimic[j]
            return abs(k) * self._velocity(src, mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_JOINT, src))
        raise UrdfError(f"no velocity limit for joint {name!r} (URDF limits need one)")

    def _effort(self, j: int) -> float:
        m = self.m
        if m.jnt_actfrclimited[j]:
            return float(np.max(np.abs(m.jnt_actfrcrange[j])))
        for a in range(m.nu):
            if (m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_trnid[a, 0] == j
                    and m.actuator_forcelimited[a]):
                return float(np.max(np.abs(m.actuator_forcerange[a])))
        return 0.0  # passive (a mimic finger): no actuator of its own

    def _fixed_frame(self, parent: str, name: str, pos, rot: np.ndarray) -> None:  # noqa: ANN001
        ET.SubElement(self.robot, "link", name=self._unique(name))
        joint = ET.SubElement(self.robot, "joint", name=f"{name}_fixed", type="fixed")
        _origin(joint, pos, rot)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=name)

    def _site(self, s: int) -> None:
        m = self.m
        name = _name(m, mujoco.mjtObj.mjOBJ_SITE, s, "site")
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.site_bodyid[s]))
        rot = quat_to_matrix(m.site_quat[s])
        if name == body:  # a site marking its body's origin (base_link) is that link already
            if np.allclose(m.site_pos[s], 0) and np.allclose(rot, np.eye(3)):
                return
            raise UrdfError(f"site {name!r} is named like its body but is not at its origin")
        self._fixed_frame(body, name, m.site_pos[s], rot)

    def _camera(self, c: int) -> None:
        m = self.m
        name = _name(m, mujoco.mjtObj.mjOBJ_CAMERA, c, "camera")
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.cam_bodyid[c]))
        self._fixed_frame(body, name, m.cam_pos[c], quat_to_matrix(m.cam_quat[c]) @ GL_FROM_CAMERA_LINK)
        self._fixed_frame(name, name + OPTICAL_SUFFIX, np.zeros(3), rpy_to_matrix(OPTICAL_RPY))


def mjcf_to_urdf(model: mujoco.MjModel, *, velocity_limits: Mapping[str, float],
                 root_body: str = "base_link", robot_name: str = "robot") -> str:
    """URDF XML of the subtree of `root_body` in a compiled MuJoCo model (robot or scene).

    velocity_limits: joint name -> |velocity| limit [rad/s or m/s]; every moving joint needs
    one except mimic joints (|multiplier| x their source's). Raises UrdfError naming what the
    URDF cannot express.
    """
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, root_body)
    if root <= 0:
        raise UrdfError(f"the model has no body {root_body!r} to root the URDF at")
    robot = _Builder(model, root, velocity_limits, robot_name).robot
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def robot_urdf(desc, model: mujoco.MjModel | None = None) -> str:  # noqa: ANN001
    """URDF of a RobotDescription: its MJCF (or `model`, a compiled scene that includes it),
    rooted at the base site's body, with robot.yaml's velocity limits."""
    if model is None:
        model = mujoco.MjModel.from_xml_path(str(desc.mjcf_path))
    vel = dict(zip(desc.limits.names, (float(v) for v in desc.limits.vel), strict=True))
    return mjcf_to_urdf(model, velocity_limits=vel, robot_name=Path(desc.mjcf_path).parent.name)

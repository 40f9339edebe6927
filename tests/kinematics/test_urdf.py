"""The URDF generated from the MJCF: the same kinematics as MuJoCo, as Pinocchio reads it."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from xr1_policy_node.kinematics import names as N
from xr1_policy_node.kinematics.urdf import UrdfError, mjcf_to_urdf, robot_urdf

REPO = Path(__file__).resolve().parents[2]
SCENE = REPO / "sim_bridge/assets/pick_place.xml"
GL_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])  # MuJoCo camera axes -> REP-103 optical axes


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE))


@pytest.fixture(scope="module")
def urdf(desc, scene) -> str:
    return robot_urdf(desc, scene)


def random_posture(desc, rng) -> dict[str, float]:
    """Every joint uniform in its limits; the base anywhere on the floor."""
    q = {}
    for name, lo, hi in zip(desc.joint_order, desc.limits.lower, desc.limits.upper, strict=True):
        q[name] = rng.uniform(lo, hi) if np.isfinite(lo) and np.isfinite(hi) else rng.uniform(-3, 3)
    for arm in N.ARMS:
        q[N.mimic_joint(arm)] = 0.5 * q[N.gripper_joint(arm)]  # where the equality puts it
    return q


def mujoco_poses(model: mujoco.MjModel, q: dict[str, float]) -> dict[str, np.ndarray]:
    """World poses (4x4) of bodies, sites and camera optical frames (MuJoCo's own FK)."""
    data = mujoco.MjData(model)
    for name, value in q.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_camlight(model, data)  # camera poses (as sim_bridge/render.py does)

    def pose(pos, mat) -> np.ndarray:  # noqa: ANN001
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = mat.reshape(3, 3), pos
        return t

    out = {model.body(b).name: pose(data.xpos[b], data.xmat[b]) for b in range(1, model.nbody)}
    out |= {model.site(s).name: pose(data.site_xpos[s], data.site_xmat[s]) for s in range(model.nsite)}
    for c in range(model.ncam):
        t = pose(data.cam_xpos[c], data.cam_xmat[c])
        t[:3, :3] = t[:3, :3] @ GL_TO_OPTICAL
        out[model.camera(c).name + "_optical_frame"] = t
    return out


def test_urdf_fk_equals_mujoco_fk_on_random_postures(desc, scene, urdf):
    pm = pin.buildModelFromXML(urdf)
    pd = pm.createData()
    assert set(pm.names[1:]) == set(desc.joint_order[3:]) | set(N.MIMIC_JOINTS)  # no base joints
    frames = [f.name for f in pm.frames if f.type == pin.FrameType.BODY]
    compared = set(frames) & set(mujoco_poses(scene, random_posture(desc, np.random.default_rng(0))))
    # every robot body below the base, both EE sites, every camera's optical frame
    assert {"torso_link", "left_finger", "right_arm_link7", *N.EE_SITES.values(),
            *N.CAMERA_FRAME_IDS.values()} <= compared
    rng = np.random.default_rng(16)
    for _ in range(25):
        q = random_posture(desc, rng)
        mj = mujoco_poses(scene, q)
        base_inv = np.linalg.inv(mj["base_link"])
        qp = pin.neutral(pm)
        for j in range(1, pm.njoints):
            qp[pm.joints[j].idx_q] = q[pm.names[j]]
        pin.framesForwardKinematics(pm, pd, qp)
        for name in compared:
            expected = base_inv @ mj[name]  # URDF poses are in base_link
            got = pd.oMf[pm.getFrameId(name, pin.FrameType.BODY)].homogeneous
            np.testing.assert_allclose(got, expected, atol=1e-9, err_msg=name)


def test_one_description_robot_file_and_scene_give_the_same_urdf(desc, urdf):
    assert robot_urdf(desc) == urdf  # robot.xml alone, or compiled inside the task scene


def test_urdf_has_limits_mimics_visuals_and_ros_camera_frames(desc, urdf):
    robot = ET.fromstring(urdf)
    joints = {j.get("name"): j for j in robot.findall("joint")}
    elbow = joints["left_arm_joint4"]
    assert elbow.get("type") == "revolute"
    lim = elbow.find("limit")
    assert (float(lim.get("lower")), float(lim.get("upper"))) == (-2.8, 0.1)
    assert float(lim.get("effort")) == 150.0  # the actuator's force range
    assert float(lim.get("velocity")) == desc.limits.vel[desc.index("left_arm_joint4")]
    mimic = joints["left_gripper_mimic"].find("mimic")
    assert (mimic.get("joint"), float(mimic.get("multiplier"))) == ("left_gripper", 0.5)
    assert joints["torso_lift"].get("type") == "prismatic"
    links = {link.get("name"): link for link in robot.findall("link")}
    assert links["base_link"].find("visual/geometry/box") is not None
    assert len(links["left_arm_link3"].findall("visual")) == 3  # capsule: cylinder + 2 spheres
    # REP-103: <camera> link x forward, its optical frame z forward, x right, y down
    ego = joints["ego_camera_optical_frame_fixed"]
    assert ego.find("parent").get("link") == "ego_camera"
    assert ego.find("origin").get("rpy") == f"{-np.pi / 2!r} 0 {-np.pi / 2!r}"
    materials = {m.get("name") for m in robot.findall("material")}
    assert {v.get("name") for v in robot.iter("material") if v.find("color") is None} <= materials


def test_bad_mjcf_is_a_clear_error(scene, desc):
    vel = dict(zip(desc.limits.names, desc.limits.vel, strict=True))
    with pytest.raises(UrdfError, match="no body 'nope'"):
        mjcf_to_urdf(scene, velocity_limits=vel, root_body="nope")
    with pytest.raises(UrdfError, match="no velocity limit for joint 'left_arm_joint2'"):
        mjcf_to_urdf(scene, velocity_limits={k: v for k, v in vel.items() if k != "left_arm_joint2"})
    two = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="base_link"><body name="b"><joint name="a" axis="1 0 0"/>'
        '<joint name="c" axis="0 1 0"/><geom size="0.1"/></body></body></worldbody></mujoco>')
    with pytest.raises(UrdfError, match="body 'b' has 2 joints"):
        mjcf_to_urdf(two, velocity_limits={"a": 1.0, "c": 1.0})


def test_cli_writes_the_urdf(tmp_path, urdf):
    out = tmp_path / "robot.urdf"
    proc = subprocess.run([sys.executable, "-m", "xr1_policy_node.kinematics", "urdf", "--out",
                           str(out)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text() == urdf

"""TF, odometry and camera info of the bridge, without a ROS graph: the transforms published
from the URDF match MuJoCo, and a point projected through CameraInfo + TF lands on the pixels
MuJoCo renders it at."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from std_msgs.msg import Header

from sim_bridge.camera_info import camera_intrinsics
from sim_bridge.odometry import PlanarOdometry
from sim_bridge.robot_state import camera_info_msg, camera_info_topic
from sim_bridge.sim import SimCore
from sim_bridge.tf_tree import Edge, TfTree, chain
from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.names import CAMERA_FRAME_IDS
from xr1_policy_node.kinematics.urdf import robot_urdf

W = H = 224


@pytest.fixture(scope="module")
def core() -> SimCore:
    from sim_bridge.config import SimConfig

    return SimCore(SimConfig(cameras_enabled=False))


@pytest.fixture(scope="module")
def tree(core) -> TfTree:
    desc = RobotDescription.load(core.cfg.resolve(core.cfg.robot_yaml))
    return TfTree(robot_urdf(desc, core.model))


def pose_mj(pos, mat) -> np.ndarray:  # noqa: ANN001
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = np.reshape(mat, (3, 3)), pos
    return t


def set_posture(core: SimCore, rng: np.random.Generator) -> dict[str, float]:
    """A random posture within limits, set in the sim's data (mimic fingers at half)."""
    m, d, idx = core.model, core.data, core.index
    q = rng.uniform(np.maximum(idx.lower, -3), np.minimum(idx.upper, 3))
    d.qpos[idx.qpos_adr] = q
    for arm in ("left", "right"):
        d.qpos[m.jnt_qposadr[m.joint(f"{arm}_gripper_mimic").id]] = 0.5 * q[idx.joint_order.index(f"{arm}_gripper")]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_camlight(m, d)
    return dict(zip(idx.joint_order, q.tolist(), strict=True))


def test_tf_tree_and_odometry_compose_to_mujoco_world_poses(core, tree):
    """odom -> base_link (odometry) then the URDF's joints (tf, tf_static) = MuJoCo's FK."""
    m, d = core.model, core.data
    odometry = PlanarOdometry(m)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = set_posture(core, rng)
        odo = odometry(q, dict.fromkeys(q, 0.0))
        edges = [Edge("odom", "base_link", odo.translation, odo.rotation),
                 *tree.fixed(), *tree.moving(q)]
        for arm in ("left", "right"):
            s = m.site(f"{arm}_ee").id
            np.testing.assert_allclose(chain(edges, "odom", f"{arm}_ee"),
                                       pose_mj(d.site_xpos[s], d.site_xmat[s]), atol=1e-9)
        for body in ("left_finger", "head_tilt_link", "right_arm_link4"):
            b = m.body(body).id
            np.testing.assert_allclose(chain(edges, "odom", body),
                                       pose_mj(d.xpos[b], d.xmat[b]), atol=1e-9)
        c = m.camera("ego_camera").id
        optical = pose_mj(d.cam_xpos[c], d.cam_xmat[c])
        optical[:3, :3] = optical[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # GL -> REP-103 optical
        np.testing.assert_allclose(chain(edges, "odom", "ego_camera_optical_frame"), optical,
                                   atol=1e-9)


def test_odometry_twist_is_in_the_base_frame(core):
    odometry = PlanarOdometry(core.model)
    pos = {"base_x": 1.0, "base_y": -2.0, "base_yaw": np.pi / 2}
    odo = odometry(pos, {"base_x": 0.0, "base_y": 0.3, "base_yaw": 0.1})  # world +y = base +x
    np.testing.assert_allclose(odo.linear, [0.3, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(odo.angular, [0.0, 0.0, 0.1])
    np.testing.assert_allclose(odo.translation, [1.0, -2.0, 0.0])
    np.testing.assert_allclose(odo.rotation, [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)


def project(info, optical_T_point: np.ndarray) -> np.ndarray:  # noqa: ANN001
    """Pixel of a point given in the optical frame, through CameraInfo.p (what ROS tools do)."""
    p = np.reshape(info.p, (3, 4)) @ np.r_[optical_T_point, 1.0]
    return p[:2] / p[2]


def render_ego(core: SimCore, changes: dict[str, float]) -> tuple[np.ndarray, dict[str, float]]:
    """Segmentation image of the ego camera at home posture + `changes`, and the joint positions."""
    m, d, idx = core.model, core.data, core.index
    core.reset()
    for name, value in changes.items():
        d.qpos[idx.qpos_adr[idx.joint_order.index(name)]] = value
    for arm in ("left", "right"):  # the mimic finger where its equality puts it
        opening = d.qpos[idx.qpos_adr[idx.joint_order.index(f"{arm}_gripper")]]
        d.qpos[m.jnt_qposadr[m.joint(f"{arm}_gripper_mimic").id]] = 0.5 * opening
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_camlight(m, d)
    renderer = mujoco.Renderer(m, H, W)
    renderer.enable_segmentation_rendering()
    try:
        renderer.update_scene(d, "ego_camera")
        seg = renderer.render()
    finally:
        renderer.close()
    return seg, dict(zip(idx.joint_order, core.joint_positions().tolist(), strict=True))


@pytest.mark.parametrize("aside", [False, True])
def test_projected_grippers_land_on_the_rendered_grippers(core, tree, aside):
    """Home posture (both grippers in the ego view), or looking a little aside."""
    m = core.model
    look = {"head_pan": 0.15, "waist_yaw": -0.1} if aside else {}
    info = camera_info_msg(camera_intrinsics(m, "ego_camera", W, H),
                           Header(frame_id=CAMERA_FRAME_IDS["ego"]))

    def pixels(seg: np.ndarray, geoms: list[int]) -> tuple[np.ndarray, np.ndarray]:
        ys, xs = np.nonzero((seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(seg[..., 0], geoms))
        return xs, ys

    # open grippers (home): each finger pad, a box, is seen whole; its projected centre is the
    # centroid of its pixels within 1 px
    seg, q = render_ego(core, look)
    edges = [*tree.fixed(), *tree.moving(q)]
    cam_inv = np.linalg.inv(chain(edges, "base_link", info.header.frame_id))
    pads = {arm: [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name
                  in (f"{arm}_finger", f"{arm}_finger_mimic")] for arm in ("left", "right")}
    for g in pads["left"] + pads["right"]:
        centre = chain(edges, "base_link", m.body(m.geom_bodyid[g]).name) @ np.r_[m.geom_pos[g], 1]
        uv = project(info, (cam_inv @ centre)[:3])
        xs, ys = pixels(seg, [g])
        assert len(xs) > 20, f"pad geom {g} not in the ego view"
        assert np.hypot(xs.mean() - uv[0], ys.mean() - uv[1]) < 1.0, (g, uv, xs.mean(), ys.mean())
    # closed grippers: the EE site (between the closed fingertips) lands on the gripper's
    # pixels, within 2 px
    seg, q = render_ego(core, look | {"left_gripper": 0.0, "right_gripper": 0.0})
    edges = [*tree.fixed(), *tree.moving(q)]
    cam_inv = np.linalg.inv(chain(edges, "base_link", info.header.frame_id))
    for arm in ("left", "right"):
        uv = project(info, (cam_inv @ chain(edges, "base_link", f"{arm}_ee"))[:3, 3])
        xs, ys = pixels(seg, pads[arm])
        assert xs.min() <= uv[0] <= xs.max() and ys.min() <= uv[1] <= ys.max(), (arm, uv)
        assert np.min(np.hypot(xs - uv[0], ys - uv[1])) < 2.0, (arm, uv)


def test_camera_info_is_the_pinhole_mujoco_renders_with(core):
    k = camera_intrinsics(core.model, "ego_camera", 320, 240)  # fovy 70 deg, vertical
    assert k.fx == k.fy == pytest.approx(120.0 / np.tan(np.radians(35.0)))
    assert (k.cx, k.cy) == (159.5, 119.5)
    info = camera_info_msg(k, Header(frame_id="ego_camera_optical_frame"))
    assert (info.width, info.height, info.distortion_model) == (320, 240, "plumb_bob")
    assert list(info.p) == [k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0]
    assert camera_info_topic("camera/ego/image_raw") == "camera/ego/camera_info"


def test_bad_camera_input_is_a_clear_error(core):
    with pytest.raises(ValueError, match="scene has no camera 'nope'"):
        camera_intrinsics(core.model, "nope", W, H)
    with pytest.raises(ValueError, match="must be positive"):
        camera_intrinsics(core.model, "ego_camera", 0, H)
    with pytest.raises(ValueError, match="not XML"):
        TfTree("<robot")
    from sim_bridge.config import SimConfig

    with pytest.raises(ValueError, match="frame_prefix '/robot1/'"):
        SimConfig(frame_prefix="/robot1/")

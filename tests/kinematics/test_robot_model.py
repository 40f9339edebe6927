"""The robot files: MJCF compiles and steps without warnings, names match the contract,
the arms hold their posture under gravity, and robot.yaml loads and cross-checks."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from xr1_policy_node.kinematics import DescriptionError, RobotDescription
from xr1_policy_node.kinematics import names as N

ROBOT_DIR = N.ROBOT_DIR


def _warnings(data: mujoco.MjData) -> list[str]:
    return [f"{mujoco.mjtWarning(i).name}: {w.number}" for i, w in enumerate(data.warning)
            if w.number > 0]


@pytest.mark.parametrize("xml", ["scene.xml", "robot.xml"])
def test_compiles_and_steps_without_warnings(xml: str) -> None:
    # Menagerie-style: compile, step with random targets, fail on any MuJoCo warning.
    m = mujoco.MjModel.from_xml_path(str(ROBOT_DIR / xml))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for k in range(1500):
        if k % 100 == 0:
            lo, hi = m.actuator_ctrlrange.T
            d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(m, d)
    assert not _warnings(d), _warnings(d)
    assert np.isfinite(d.qpos).all()


def test_names_match_contract() -> None:
    m = mujoco.MjModel.from_xml_path(str(N.SCENE_XML))
    joints = [m.joint(i).name for i in range(m.njnt)]
    assert [j for j in joints if j not in N.MIMIC_JOINTS] == list(N.JOINT_ORDER)
    assert set(N.MIMIC_JOINTS) <= set(joints)
    assert [m.actuator(i).name for i in range(m.nu)] == list(N.ACTUATORS)
    for i in range(m.nu):
        # base: velocity actuators (gain on velocity); others: position (gain on position)
        name = m.actuator(i).name
        bias = m.actuator_biasprm[i]
        if name in N.VELOCITY_ACTUATORS:
            assert bias[1] == 0 and bias[2] < 0, name
        else:
            assert bias[1] < 0, name
    for s in [*N.EE_SITES.values(), N.BASE_SITE]:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) >= 0, s
    for c in N.CAMERAS.values():
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, c) >= 0, c
    assert m.nkey == 0  # no keyframes in the robot files


def _hold_home(seconds: float) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
    desc = RobotDescription.load(N.ROBOT_YAML)
    m = mujoco.MjModel.from_xml_path(str(N.SCENE_XML))
    d = mujoco.MjData(m)
    for i, j in enumerate(desc.joint_order):
        d.qpos[m.joint(j).qposadr[0]] = desc.home[i]
        if j not in desc.base_joints:
            d.ctrl[m.actuator(j).id] = desc.home[i]
    for mj, (j, k) in desc.mimic_joints.items():
        d.qpos[m.joint(mj).qposadr[0]] = k * desc.home[desc.index(j)]
    mujoco.mj_forward(m, d)
    ee0 = np.array([d.site(s).xpos for s in N.EE_SITES.values()])
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
    return m, d, ee0


def test_arms_hold_posture_under_gravity() -> None:
    m, d, ee0 = _hold_home(2.0)
    ee = np.array([d.site(s).xpos for s in N.EE_SITES.values()])
    assert np.abs(ee - ee0).max() < 1e-3
    assert np.abs(d.qvel).max() < 1e-3
    assert not _warnings(d)


def test_home_pose_reaches_table_pointing_down() -> None:
    _, d, _ = _hold_home(0.0)
    for arm, s in N.EE_SITES.items():
        pos, R = d.site(s).xpos, d.site(s).xmat.reshape(3, 3)
        assert pos[2] == pytest.approx(0.95, abs=0.01)
        assert pos[0] == pytest.approx(0.45, abs=0.01)
        assert np.sign(pos[1]) == (1 if arm == "left" else -1)
        assert R[:, 2] @ np.array([0, 0, -1.0]) > 0.999  # +z approach points down


def test_gripper_opening_is_joint_value() -> None:
    m = mujoco.MjModel.from_xml_path(str(N.SCENE_XML))
    d = mujoco.MjData(m)
    d.ctrl[m.actuator("left_gripper").id] = 0.06
    for _ in range(1000):
        mujoco.mj_step(m, d)
    # the pads' inner faces are the opening apart, centred on the EE site
    gid = [g for g in range(m.ngeom) if m.geom_bodyid[g] in
           (m.body("left_finger").id, m.body("left_finger_mimic").id)]
    site = d.site("left_ee")
    ys = [(d.geom_xpos[g] - site.xpos) @ site.xmat.reshape(3, 3)[:, 0] for g in gid]
    half = m.geom_size[gid[0]][1]
    assert d.joint("left_gripper").qpos[0] == pytest.approx(0.06, abs=1e-3)
    assert max(ys) - min(ys) - 2 * half == pytest.approx(0.06, abs=1e-3)
    assert sum(ys) == pytest.approx(0.0, abs=1e-3)


def test_description_loads() -> None:
    desc = RobotDescription.load(N.ROBOT_YAML)
    assert desc.joint_order == N.JOINT_ORDER
    assert desc.action_layout.dim == 19
    assert desc.action_layout.with_rotation("rot6d").dim == 25
    assert desc.state_layout.dim == 38
    assert desc.position_joints == tuple(j for j in N.JOINT_ORDER if j not in N.BASE_JOINTS)
    assert set(desc.arms) == set(N.ARMS)
    assert desc.limits.vel.shape == (desc.n,)


def test_description_errors_name_the_problem(tmp_path: Path) -> None:
    text = (ROBOT_DIR / "robot.yaml").read_text()
    (tmp_path / "robot.xml").write_text((ROBOT_DIR / "robot.xml").read_text())
    bad = tmp_path / "robot.yaml"
    bad.write_text(text.replace("left_arm_joint4:  {pos: [-2.75, 0.05]",
                                "left_arm_joint4:  {pos: [-3.5, 0.05]"))
    with pytest.raises(DescriptionError, match="left_arm_joint4.*outside the MJCF range"):
        RobotDescription.load(bad)
    bad.write_text(text.replace("slice: [3, 6],   kind: ee_delta_rot", "slice: [3, 7],   kind: ee_delta_rot"))
    with pytest.raises(DescriptionError, match="left_ee_rot"):
        RobotDescription.load(bad)
    bad.write_text(text.replace("ee_site: left_ee", "ee_site: left_tcp"))
    with pytest.raises(DescriptionError, match="left_tcp"):
        RobotDescription.load(bad)
    with pytest.raises(DescriptionError, match="not found"):
        RobotDescription.load(tmp_path / "nope.yaml")

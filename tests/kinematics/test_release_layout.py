"""The robot under the release's 60-slot layout: gripper deltas, unused slots, zero state padding."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.codec import ActionCodec
from xr1_policy_node.kinematics.description import DescriptionError
from xr1_policy_node.kinematics.layout import ActionLayout, LayoutEntry, LayoutError

ROOT = Path(__file__).resolve().parents[2]
RELEASE = ROOT / "config/robots/xr1_bimanual/release_layout.yaml"


@pytest.fixture(scope="module")
def desc():
    return RobotDescription.load(RELEASE)


def test_the_release_table_extends_the_robot(desc):
    base = RobotDescription.load(ROOT / "config/robots/xr1_bimanual/robot.yaml")
    assert desc.joint_order == base.joint_order and desc.name == base.name
    assert desc.action_layout.dim == 60 and desc.state_layout.dim == 60


def test_state_vector_is_arm_joints_and_grippers_then_zeros(desc):
    rng = np.random.default_rng(0)
    q = desc.home + rng.uniform(-0.05, 0.05, desc.n) * (desc.limits.upper > desc.limits.lower + 0.2)
    s = ActionCodec(desc).state_vector(q)
    assert np.allclose(s[0:7], q[desc.indices(desc.groups["left_arm"])])
    assert s[7] == q[desc.index("left_gripper")] and s[15] == q[desc.index("right_gripper")]
    assert np.allclose(s[8:15], q[desc.indices(desc.groups["right_arm"])])
    assert np.all(s[16:] == 0)


def test_gripper_deltas_waist_and_unused_slots(desc):
    codec = ActionCodec(desc)
    q = desc.home.copy()
    a = np.zeros((30, 60))
    a[:, 6] = np.linspace(0, 0.01, 30)  # left gripper opens by 1 cm over the chunk
    a[:, 16] = 0.05  # waist
    a[:, 20:] = np.nan  # unused slots: never read, even when garbage
    a[:, 7] = np.nan
    t = codec.decode(a, q)
    assert t.issues == {}
    ref = q[desc.index("left_gripper")]
    np.testing.assert_allclose(t.gripper["left"], ref + a[:, 6])
    np.testing.assert_allclose(t.joints["waist_yaw"], q[desc.index("waist_yaw")] + 0.05)
    a[:, 20:] = 0.0
    a[:, 7] = 0.0
    np.testing.assert_allclose(codec.encode(t, q)[:, [6, 16]], a[:, [6, 16]], atol=1e-12)


def test_unused_must_be_masked_and_extends_must_exist(tmp_path):
    with pytest.raises(LayoutError, match="unused must be masked"):
        ActionLayout(1, "axis_angle", (LayoutEntry("pad", 0, 4, "unused", masked=False),))
    bad = tmp_path / "robot.yaml"
    bad.write_text("extends: nowhere.yaml\n")
    with pytest.raises(DescriptionError, match="extends: .*nowhere.yaml not found"):
        RobotDescription.load(bad)

"""One table of action kinds (kinematics.layout.ACTION_KINDS) for one entry type (LayoutEntry):
every kind the model config accepts, the codec decodes (and encodes back); a kind the table does
not have is refused by both, with the same message."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from xr1_policy_node.kinematics import ActionCodec, DescriptionError, RobotDescription
from xr1_policy_node.kinematics import names as N
from xr1_policy_node.kinematics.layout import ACTION_KINDS, ActionLayout, LayoutEntry
from xr1_policy_node.model import config as model_config
from xr1_policy_node.model import get_preset
from xr1_policy_node.model.config import ConfigError, XR1Config


def _swap(layout: ActionLayout, name: str, kind: str) -> ActionLayout:
    entries = tuple(dataclasses.replace(e, kind=kind) if e.name == name else e
                    for e in layout.entries)
    return ActionLayout(layout.version, layout.rotation, entries)


def _pad(layout: ActionLayout) -> ActionLayout:
    pad = LayoutEntry("pad", layout.dim, layout.dim + 2, "unused", masked=True)
    return ActionLayout(layout.version, layout.rotation, (*layout.entries, pad))


# kind -> the robot's layout with an entry of that kind (the robot's own has most of them)
VARIANTS = {
    "ee_delta_pos": lambda L: L,
    "ee_delta_rot": lambda L: L,
    "gripper_abs": lambda L: L,
    "base_vel": lambda L: L,
    "joint_delta": lambda L: L,
    "gripper_delta": lambda L: _swap(L, "left_gripper", "gripper_delta"),
    "joint_abs": lambda L: _swap(L, "waist_yaw", "joint_abs"),
    "unused": _pad,
}


def test_the_model_config_and_the_codec_share_one_entry_type_and_one_kinds_table():
    assert model_config.LayoutEntry is LayoutEntry
    assert model_config.ACTION_KINDS is ACTION_KINDS
    assert set(VARIANTS) == set(ACTION_KINDS), "a new kind needs a codec case here"


@pytest.mark.parametrize("kind", sorted(ACTION_KINDS))
def test_every_kind_the_model_config_accepts_decodes_in_the_codec(desc: RobotDescription,
                                                                   kind: str) -> None:
    layout = VARIANTS[kind](desc.action_layout)
    assert any(e.kind == kind for e in layout.entries)
    # the model config takes the table as its own (no arm / joint: those are the robot's)
    model_layout = tuple(LayoutEntry(e.name, e.start, e.stop, e.kind, masked=e.masked)
                         for e in layout.entries)
    cfg = get_preset("tiny").replace(action_dim=layout.dim, action_layout=model_layout)
    assert XR1Config.from_dict(cfg.to_dict()) == cfg
    codec = ActionCodec(desc.with_action_layout(layout))
    rng = np.random.default_rng(0)
    q = desc.home.copy()
    actions = rng.uniform(-0.05, 0.05, (4, layout.dim))
    targets = codec.decode(actions, q)
    assert targets.issues == {}
    back = codec.encode(targets, q)
    live = ~layout.masked_dims()
    np.testing.assert_allclose(back[:, live], actions[:, live], atol=1e-9)
    for e in layout.entries:
        if e.kind != kind or e.masked:
            continue
        col = actions[:, e.start]
        if kind == "joint_abs":
            np.testing.assert_allclose(targets.joints[e.joint], col)
        elif kind == "joint_delta":
            np.testing.assert_allclose(targets.joints[e.joint], col + q[desc.index(e.joint)])
        elif kind == "gripper_delta":
            np.testing.assert_allclose(targets.gripper["left"], col + q[desc.index(e.joint)])
        elif kind == "gripper_abs":
            assert any(np.allclose(g, col) for g in targets.gripper.values())
        elif kind == "base_vel":
            np.testing.assert_allclose(targets.base_twist, actions[:, e.slice])
        elif kind.startswith("ee_"):
            assert e.arm in targets.ee and targets.ee[e.arm].shape == (4, 4, 4)


def test_a_kind_not_in_the_table_is_refused_by_both_with_the_same_message(tmp_path: Path) -> None:
    why = f"action_layout[waist_yaw]: kind 'teleport' not in {sorted(ACTION_KINDS)}"
    d = get_preset("tiny").to_dict()
    d["action_layout"][7]["kind"] = "teleport"
    assert d["action_layout"][7]["name"] == "waist_yaw"
    with pytest.raises(ConfigError) as model_err:
        XR1Config.from_dict(d)
    robot = N.ROBOT_DIR
    (tmp_path / "robot.xml").write_text((robot / "robot.xml").read_text())
    text = (robot / "robot.yaml").read_text()
    old = "slice: [17, 18], kind: joint_delta"
    assert old in text
    (tmp_path / "robot.yaml").write_text(text.replace(old, "slice: [17, 18], kind: teleport"))
    with pytest.raises(DescriptionError) as robot_err:
        RobotDescription.load(tmp_path / "robot.yaml")
    assert str(model_err.value).endswith(why) and str(robot_err.value).endswith(why)

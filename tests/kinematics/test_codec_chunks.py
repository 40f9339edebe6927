"""Action decoding through the whole chunk pipeline: EE-frame semantics, round trips, anchoring,
masks and the state vector."""

import numpy as np
import pytest
from kin_helpers import random_q

from xr1_policy_node.kinematics import ActionCodec, ChunkSolver, RobotDescription
from xr1_policy_node.kinematics.rotations import exp_so3, make_T, rotation_angle

H = 30


def _chunk(desc: RobotDescription, **parts: np.ndarray) -> np.ndarray:
    a = np.zeros((H, desc.action_layout.dim))
    for name, v in parts.items():
        a[:, desc.action_layout.entry(name).slice] = v
    # grippers absolute: keep them where home has them
    for arm in desc.arms.values():
        e = desc.action_layout.entry(arm.gripper)
        if arm.gripper not in parts:
            a[:, e.slice] = desc.home[desc.index(arm.gripper)]
    return a


def test_plus_z_moves_both_grippers_along_approach(desc, solver: ChunkSolver) -> None:
    ramp = np.linspace(0.0, 0.04, H)[:, None] * np.array([0.0, 0.0, 1.0])
    a = _chunk(desc, left_ee_pos=ramp, right_ee_pos=ramp)
    ref = solver.model.ee_poses(desc.home)
    jc = solver.solve(a, desc.home, desc.home)
    assert jc.ok, jc
    for i in (9, H - 1):
        ee = solver.model.ee_poses(jc.positions[i])
        for arm in desc.arms:
            moved = ee[arm][:3, 3] - ref[arm][:3, 3]
            approach = ref[arm][:3, 2]
            assert moved @ approach == pytest.approx(ramp[i, 2], abs=1e-4)
            assert np.linalg.norm(moved - (moved @ approach) * approach) < 1e-4
            assert rotation_angle(ee[arm][:3, :3].T @ ref[arm][:3, :3]) < 1e-3


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_pure_rotation_keeps_fingertip_centre_fixed(desc, solver: ChunkSolver, axis: int) -> None:
    w = np.zeros((H, 3))
    w[:, axis] = np.linspace(0.0, 0.3, H)
    a = _chunk(desc, left_ee_rot=w, right_ee_rot=-w)
    ref = solver.model.ee_poses(desc.home)
    jc = solver.solve(a, desc.home, desc.home)
    assert jc.ok, jc
    ee = solver.model.ee_poses(jc.positions[-1])
    for arm, sign in (("left", 1), ("right", -1)):
        assert np.linalg.norm(ee[arm][:3, 3] - ref[arm][:3, 3]) < 1e-4
        R_rel = ref[arm][:3, :3].T @ ee[arm][:3, :3]
        assert np.abs(R_rel - exp_so3(sign * w[-1])).max() < 1e-3


@pytest.mark.parametrize("rotation", ["axis_angle", "rot6d"])
def test_encode_inverts_decode(desc, model, rotation: str) -> None:
    d = desc.with_action_layout(desc.action_layout.with_rotation(rotation))
    codec = ActionCodec(d, model)
    rng = np.random.default_rng(1)
    q_ref = random_q(d, rng)
    targets = ActionCodec(desc, model).decode(rng.normal(0, 0.05, (H, 19)), q_ref)
    a = codec.encode(targets, q_ref)
    assert a.shape == (H, d.action_layout.dim)
    back = codec.decode(a, q_ref)
    for arm in targets.ee:
        assert np.abs(back.ee[arm] - targets.ee[arm]).max() < 1e-12
    np.testing.assert_allclose(back.base_twist, targets.base_twist, atol=1e-12)
    for j in targets.joints:
        np.testing.assert_allclose(back.joints[j], targets.joints[j], atol=1e-12)
    assert not back.issues
    # and decode(encode) on actions too
    np.testing.assert_allclose(codec.encode(back, q_ref), a, atol=1e-12)


def test_re_anchoring_a_prefix_to_a_new_state(desc, codec: ActionCodec) -> None:
    # what the runtime does with committed actions: decode against the old state, encode
    # against the new one: the absolute targets are the same
    rng = np.random.default_rng(2)
    q_old, q_new = random_q(desc, rng), random_q(desc, rng)
    a_old = rng.normal(0, 0.03, (6, 19))
    t = codec.decode(a_old, q_old)
    a_new = codec.encode(t, q_new)
    t2 = codec.decode(a_new, q_new)
    for arm in t.ee:
        assert np.abs(t2.ee[arm] - t.ee[arm]).max() < 1e-12


def test_chunk_anchoring_independent_of_robot_motion(desc, solver: ChunkSolver) -> None:
    # the same chunk decoded against its producing state gives the same targets however far
    # the robot moved since (warm_q): absolute targets, never cumulative from the current pose
    rng = np.random.default_rng(4)
    q_ref = random_q(desc, rng, spread=0.1)
    a = _chunk(desc, left_ee_pos=np.linspace(0, 0.03, H)[:, None] * [1.0, 0.0, 0.0],
               right_ee_pos=np.linspace(0, 0.03, H)[:, None] * [0.0, 1.0, 0.0],
               waist_yaw=np.linspace(0, 0.1, H)[:, None], torso_lift=np.full((H, 1), 0.02))
    q_ref[desc.index("torso_lift")] = 0.1
    results = []
    for moved in (0.0, 0.05, 0.15):
        warm = q_ref.copy()
        for arm in desc.arms.values():
            idx = desc.indices(arm.joints)
            warm[idx] += rng.normal(0, moved, 7)
        warm[desc.index("waist_yaw")] += moved
        warm[:3] += [moved * 5, -moved, moved]  # the base drove away too
        jc = solver.solve(a, q_ref, warm)
        assert jc.ok, (moved, jc.clamps, jc.ik_pos_err)
        results.append(jc)
    targets = solver.codec.decode(a, q_ref)
    for jc in results:
        for i in (0, H // 2, H - 1):
            ee = solver.model.ee_poses(jc.positions[i])
            for arm in desc.arms:
                assert np.linalg.norm(ee[arm][:3, 3] - targets.ee[arm][i][:3, 3]) < 1e-4
            np.testing.assert_allclose(jc.positions[i, desc.index("waist_yaw")],
                                       q_ref[desc.index("waist_yaw")] + a[i, 17], atol=1e-12)
            np.testing.assert_allclose(jc.positions[i, desc.index("torso_lift")], 0.12, atol=1e-12)


def test_masked_entries_are_ignored(desc, model) -> None:
    d = desc.with_action_layout(desc.action_layout.with_masked("right_ee_pos", "right_ee_rot",
                                                               "base_twist", "waist_yaw"))
    codec = ActionCodec(d, model)
    a = np.full((H, 19), 0.02)
    a[:, d.action_layout.entry("right_ee_pos").slice] = np.nan  # masked: never looked at
    t = codec.decode(a, d.home)
    assert "right" not in t.ee and "left" in t.ee
    assert t.base_twist is None and "waist_yaw" not in t.joints
    assert not t.issues
    np.testing.assert_array_equal(d.action_layout.masked_dims()[7:13], True)
    jc = ChunkSolver(d, model).solve(a, d.home, d.home)
    right = d.indices(d.arms["right"].joints)
    np.testing.assert_array_equal(jc.positions[:, right], np.tile(d.home[right], (H, 1)))
    np.testing.assert_array_equal(jc.base_twist, 0.0)


def test_state_vector(desc, codec: ActionCodec) -> None:
    rng = np.random.default_rng(5)
    q = random_q(desc, rng)
    s = codec.state_vector(q)
    assert s.shape == (desc.state_layout.dim,) == (38,)
    ee = codec.model.ee_poses(q)
    np.testing.assert_allclose(s[0:3], ee["left"][:3, 3])
    np.testing.assert_allclose(s[3:9], np.r_[ee["left"][:3, 0], ee["left"][:3, 1]])
    np.testing.assert_allclose(s[10:17], q[desc.indices(desc.arms["left"].joints)])
    # base odometry does not enter the state
    q2 = q.copy()
    q2[:3] += [1.0, -2.0, 0.5]
    np.testing.assert_allclose(codec.state_vector(q2), s)
    # a name -> value mapping in any order gives the same vector
    shuffled = dict(reversed(list(zip(desc.joint_order, q, strict=True))))
    np.testing.assert_allclose(codec.state_vector(shuffled), s)


def test_target_relative_to_reference(desc, codec: ActionCodec) -> None:
    # T_target = T_ref a: the delta is expressed in the reference EE frame
    rng = np.random.default_rng(6)
    q = random_q(desc, rng)
    a = np.zeros((1, 19))
    a[0, 0:3] = [0.01, 0.02, 0.03]
    a[0, 3:6] = [0.1, -0.2, 0.05]
    t = codec.decode(a, q)
    T_ref = codec.model.ee_poses(q)["left"]
    np.testing.assert_allclose(t.ee["left"][0], T_ref @ make_T(exp_so3(a[0, 3:6]), a[0, 0:3]),
                               atol=1e-12)

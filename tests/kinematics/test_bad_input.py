"""Bad input: a clear reason, and the output is always finite and within limits (worst: hold)."""

import numpy as np
import pytest
from kin_helpers import random_q

from xr1_policy_node.kinematics import (
    ActionCodec,
    ActionShapeError,
    ChunkSolver,
    JointStateError,
    RobotDescription,
    SafetyError,
    SafetyGuard,
    Smoother,
    SmootherError,
    joint_vector,
    joint_vector_from,
)
from xr1_policy_node.kinematics.rotations import rotation_angle

H = 30


def _within_limits(desc: RobotDescription, positions: np.ndarray) -> bool:
    lo, hi = np.array(desc.limits.lower), np.array(desc.limits.upper)
    return bool(np.all(np.isfinite(positions)) and np.all(positions >= lo - 1e-12)
                and np.all(positions <= hi + 1e-12))


def _base_chunk(desc: RobotDescription) -> np.ndarray:
    a = np.zeros((H, desc.action_layout.dim))
    a[:, 6] = a[:, 13] = 0.05
    a[:, 2] = np.linspace(0, 0.02, H)
    return a


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nonfinite_actions_hold_that_part(desc, solver: ChunkSolver, bad: float) -> None:
    a = _base_chunk(desc)
    a[5, 1] = bad  # left position at step 5
    a[7, 4] = bad  # left rotation at step 7
    a[3:, 13] = bad  # right gripper from step 3
    a[10, 15] = bad  # base vy
    a[12, 17] = bad  # waist delta
    jc = solver.solve(a, desc.home, desc.home)
    assert jc.issues == {"nonfinite:left_ee_pos": 1, "nonfinite:left_ee_rot": 1,
                         "nonfinite:right_gripper": H - 3, "nonfinite:base_twist": 1,
                         "nonfinite:waist_yaw": 1}
    assert _within_limits(desc, jc.positions) and np.isfinite(jc.base_twist).all()
    g = desc.index("right_gripper")
    np.testing.assert_allclose(jc.positions[3:, g], 0.05)  # held at the last good value
    np.testing.assert_allclose(jc.positions[5], jc.positions[4], atol=1e-12)  # left held
    np.testing.assert_array_equal(jc.base_twist[10], 0.0)


def test_wrong_shapes_and_bad_reference_hold(desc, solver: ChunkSolver) -> None:
    for a in (np.zeros((H, 18)), np.zeros(19), np.zeros((0, 19))):
        jc = solver.solve(a, desc.home, desc.home)
        assert "expected (H >= 1, 19)" in jc.fault
        assert _within_limits(desc, jc.positions)
        np.testing.assert_array_equal(jc.positions, np.tile(desc.home, (jc.horizon, 1)))
    with pytest.raises(ActionShapeError, match="shape"):
        solver.codec.decode(np.zeros((H, 20)), desc.home)
    ref = dict(zip(desc.joint_order, desc.home, strict=True))
    del ref["left_arm_joint3"]
    jc = solver.solve(_base_chunk(desc), ref, desc.home)
    assert "left_arm_joint3" in jc.fault and not jc.ok
    bad_ref = np.array(desc.home)
    bad_ref[4] = np.nan
    assert "waist_yaw" in solver.solve(_base_chunk(desc), bad_ref, desc.home).fault
    with pytest.raises(JointStateError, match=r"shape \(22,\)"):
        solver.solve(_base_chunk(desc), desc.home, desc.home[:-1])  # nothing to hold


def test_joint_state_in_another_order(desc) -> None:
    rng = np.random.default_rng(0)
    q = random_q(desc, rng)
    names = [*reversed(desc.joint_order), "left_gripper_mimic"]
    values = [*reversed(q.tolist()), 0.01]
    np.testing.assert_array_equal(joint_vector_from(desc, names, values), q)
    with pytest.raises(JointStateError, match="head_tilt"):
        joint_vector_from(desc, [n for n in names if n != "head_tilt"],
                          [v for n, v in zip(names, values, strict=True) if n != "head_tilt"])
    with pytest.raises(JointStateError, match="2 names but 1"):
        joint_vector_from(desc, ["a", "b"], [1.0])
    with pytest.raises(JointStateError, match="duplicate"):
        joint_vector_from(desc, ["base_x", "base_x"], [1.0, 2.0])
    with pytest.raises(JointStateError, match="non-finite.*base_y"):
        joint_vector(desc, np.r_[0.0, np.inf, np.zeros(desc.n - 2)])


def test_invalid_and_unnormalised_rot6d(desc, model) -> None:
    d = desc.with_action_layout(desc.action_layout.with_rotation("rot6d"))
    codec = ActionCodec(d, model)
    ident = np.array([1.0, 0, 0, 0, 1.0, 0])
    a = np.zeros((4, d.action_layout.dim))
    left = d.action_layout.entry("left_ee_rot").slice
    right = d.action_layout.entry("right_ee_rot").slice
    a[:, left] = a[:, right] = ident
    a[1, left] = [0, 0, 0, 0, 1, 0]  # zero first column: invalid
    a[2, left] = [1, 0, 0, 2, 0, 0]  # parallel columns: invalid
    a[3, left] = [2.0, 0, 0, 0.1, 0.5, 0]  # usable after Gram-Schmidt, but not normalised
    a[0, left] = [1, 0, 0, 0, 1, 0]
    t = codec.decode(a, d.home)
    assert t.issues == {"invalid_rotation:left_ee_rot": 2, "rot6d_not_normalised:left_ee_rot": 1}
    np.testing.assert_allclose(t.ee["left"][1], t.ee["left"][0])  # held
    R = t.ee["left"][3][:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    jc = ChunkSolver(d, model).solve(a, d.home, d.home)
    assert _within_limits(d, jc.positions)


def test_out_of_workspace_and_huge_steps_are_clamped(desc, solver: ChunkSolver) -> None:
    a = _base_chunk(desc)
    a[:, 0:3] = [0.0, 0.0, 3.0]  # 3 m along the approach axis (down): through the floor
    a[:, 10:13] = [0.0, 0.0, 2.5]  # right: a huge rotation at once
    a[:, 14:17] = [5.0, -5.0, 9.0]  # base far over its caps
    jc = solver.solve(a, desc.home, desc.home)
    c = jc.clamps
    assert c["workspace:left"] > 0 and c["ee_step_pos:left"] > 0
    assert c["ee_step_rot:right"] > 0 and c["base_vel"] == 3 * H
    assert np.sum(jc.clamp_counts) == sum(c.values())
    assert _within_limits(desc, jc.positions)
    np.testing.assert_allclose(np.abs(jc.base_twist), np.tile(desc.safety.base_vel, (H, 1)))
    # the per-step limit holds along the chunk: no target jumps more than the cap
    ee = [solver.model.ee_poses(p) for p in jc.positions]
    ref = solver.model.ee_poses(desc.home)
    prev = ref
    for e in ee:
        assert np.linalg.norm(e["left"][:3, 3] - prev["left"][:3, 3]) <= \
            desc.safety.max_ee_step_pos + 1e-4
        assert rotation_angle(prev["right"][:3, :3].T @ e["right"][:3, :3]) <= \
            desc.safety.max_ee_step_rot + 1e-3
        assert e["left"][2, 3] >= desc.safety.workspace_min[2] - 1e-4
        prev = e


def test_unreachable_target_is_best_effort_and_flagged(desc, solver: ChunkSolver) -> None:
    # inside the workspace box but beyond the arm's reach (far to the other side)
    a = _base_chunk(desc)
    ref = solver.model.ee_poses(desc.home)["left"]
    goal = np.array([0.9, -0.7, 0.75])
    step = ref[:3, :3].T @ (goal - ref[:3, 3])  # in the reference EE frame
    a[:, 0:3] = np.linspace(0, 1, H)[:, None] * step
    jc = solver.solve(a, desc.home, desc.home)
    assert not jc.ok and jc.clamps.get("ik_best_effort:left", 0) > 0
    assert not jc.ik_converged["left"][-1] and jc.ik_pos_err["left"][-1] > 0.01
    assert jc.ik_converged["right"].all()
    assert _within_limits(desc, jc.positions)


def test_safety_guard_clamps_are_counted(desc) -> None:
    g = SafetyGuard(desc, control_dt=0.01)
    n = len(desc.position_joints)
    lo, hi = g.lower, g.upper
    with pytest.raises(SafetyError, match="no previous command"):
        g.check(np.full(n, np.nan))
    with pytest.raises(ValueError, match="position_joints"):
        g.check(np.zeros(n + 1))
    home = np.array(desc.home[desc.indices(desc.position_joints)])
    out = g.check(home, np.zeros(n), np.zeros(3))
    assert out.clamps == 0
    p = home.copy()
    p[3] = hi[3] + 1.0  # beyond a limit and a big jump
    v = np.zeros(n)
    v[5] = 100.0
    v[6] = np.nan
    out = g.check(p, v, np.array([np.inf, 9.0, 0.0]))
    j3, j5, j6 = (desc.position_joints[i] for i in (3, 5, 6))
    assert g.counts[f"joint_limit:{j3}"] == 1 and g.counts[f"position_step:{j3}"] == 1
    assert g.counts[f"velocity:{j5}"] == 1 and g.counts["nonfinite_velocity"] == 1
    assert g.counts["nonfinite_base_twist"] == 1 and g.counts["base_vel"] == 1
    assert out.clamps == g.counts.total
    assert np.all(out.positions <= hi) and np.all(out.positions >= lo)
    assert abs(out.positions[3] - home[3]) <= g.vel_max[3] * 0.01 * g.STEP_SLACK + 1e-12
    assert np.all(np.abs(out.velocities) <= g.vel_max) and np.isfinite(out.velocities).all()
    np.testing.assert_array_equal(out.base_twist, [0.0, desc.safety.base_vel[1], 0.0])
    held = out.positions.copy()
    out = g.check(np.full(n, np.nan))  # non-finite command: hold the last good one
    np.testing.assert_array_equal(out.positions, held)
    assert g.counts["nonfinite_position"] == n


def test_smoother_rejects_bad_waypoints(desc) -> None:
    s = Smoother(desc, 0.01)
    n = s.n
    with pytest.raises(SmootherError, match="shape"):
        s.set_waypoint(np.zeros(n - 1))
    bad = np.zeros(n)
    bad[2] = np.nan
    with pytest.raises(SmootherError, match="not finite.*" + desc.position_joints[2]):
        s.set_waypoint(np.array(desc.home[desc.indices(desc.position_joints)]), bad)
    with pytest.raises(SmootherError, match="min_duration"):
        s.set_waypoint(np.array(desc.home[desc.indices(desc.position_joints)]), min_duration=-1)
    pos, vel, acc = s.update()  # still fine: at rest at home
    assert np.isfinite(pos).all() and not vel.any()


def test_workspace_limit_never_creates_motion(desc, solver: ChunkSolver) -> None:
    """An arm already outside the box with zero deltas stays put; deltas back inside are
    followed; deltas further out stop at the limit (the box never pulls a still arm)."""
    from xr1_policy_node.kinematics.safety import ClampCounter, EETargetLimiter

    lim = EETargetLimiter(desc.safety)
    ref = np.eye(4)
    ref[:3, 3] = [0.5, 0.0, desc.safety.workspace_min[2] - 0.1]  # 10 cm below the box
    targets = np.repeat(ref[None], 3, axis=0)
    targets[1, 2, 3] += 0.02  # back toward the box
    targets[2, 2, 3] -= 0.03  # further out than step 1
    c = ClampCounter()
    out = lim.clamp("left", targets, ref, c)
    assert out[0, 2, 3] == ref[2, 3]  # still: not pulled up into the box
    assert out[1, 2, 3] == pytest.approx(ref[2, 3] + 0.02)  # back in: followed
    assert out[2, 2, 3] == pytest.approx(ref[2, 3] + 0.02)  # further out: held where it was
    assert c["workspace:left"] == 1

    rng = np.random.default_rng(7)
    lo, hi = desc.limits.lower.copy(), desc.limits.upper.copy()
    lo[~np.isfinite(lo)], hi[~np.isfinite(hi)] = 0.0, 0.0
    tried = 0
    zero = np.zeros((H, desc.action_layout.dim))  # every EE delta zero: nothing is commanded
    while tried < 15:
        q = desc.home.copy()
        arm = desc.indices(desc.groups["left_arm"])
        q[arm] = rng.uniform(lo[arm], hi[arm])
        p = solver.model.ee_poses(q)["left"][:3, 3]
        if np.all((p >= desc.safety.workspace_min) & (p <= desc.safety.workspace_max)):
            continue
        tried += 1
        jc = solver.solve(zero, q, q)
        moved = max(np.linalg.norm(solver.model.ee_poses(x)["left"][:3, 3] - p) for x in jc.positions)
        assert moved < 2e-3, (q[arm], p, moved, jc.clamps)

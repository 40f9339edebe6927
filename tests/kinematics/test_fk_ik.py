"""MuJoCo and Pinocchio agree on EE poses; IK properties (hypothesis)."""

import mujoco
import numpy as np
import pinocchio as pin
from hypothesis import given, settings
from hypothesis import strategies as st
from kin_helpers import random_q

from xr1_policy_node.kinematics import ArmIK, RobotDescription, RobotModel
from xr1_policy_node.kinematics import names as N
from xr1_policy_node.kinematics.rotations import exp_so3, make_T, rotation_angle

SEEDS = st.integers(min_value=0, max_value=2**32 - 1)


def test_mujoco_and_pinocchio_agree_on_ee_poses(desc: RobotDescription, model: RobotModel) -> None:
    m = mujoco.MjModel.from_xml_path(str(desc.mjcf_path))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    lo = np.where(np.isfinite(desc.limits.lower), desc.limits.lower, -3.0)
    hi = np.where(np.isfinite(desc.limits.upper), desc.limits.upper, 3.0)
    for _ in range(100):
        q = rng.uniform(lo, hi)
        for i, j in enumerate(desc.joint_order):
            d.qpos[m.joint(j).qposadr[0]] = q[i]
        for mj, (j, k) in desc.mimic_joints.items():
            d.qpos[m.joint(mj).qposadr[0]] = k * q[desc.index(j)]
        mujoco.mj_kinematics(m, d)
        # world frame (base joints included) ...
        pin.framesForwardKinematics(model.model, model.data, model.pin_q(q, base_frame=False))
        for arm, site in N.EE_SITES.items():
            T = model.data.oMf[model.ee_frame[arm]]
            assert np.abs(T.translation - d.site(site).xpos).max() < 1e-9
            assert np.abs(T.rotation - d.site(site).xmat.reshape(3, 3)).max() < 1e-9
        # ... and the base frame used everywhere else
        Tb = np.eye(4)
        Tb[:3, :3] = d.site(N.BASE_SITE).xmat.reshape(3, 3)
        Tb[:3, 3] = d.site(N.BASE_SITE).xpos
        ee = model.ee_poses(q)
        for arm, site in N.EE_SITES.items():
            Tw = np.eye(4)
            Tw[:3, :3], Tw[:3, 3] = d.site(site).xmat.reshape(3, 3), d.site(site).xpos
            assert np.abs(np.linalg.inv(Tb) @ Tw - ee[arm]).max() < 1e-9


def _ik(desc: RobotDescription, model: RobotModel, arm: str) -> ArmIK:
    key = f"_ik_{arm}"
    if not hasattr(_ik, key):
        setattr(_ik, key, ArmIK(desc, arm, model))
    return getattr(_ik, key)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, arm=st.sampled_from(N.ARMS))
def test_ik_reaches_reachable_targets(desc, model, seed: int, arm: str) -> None:
    # the target is the FK of a random configuration, so it is reachable by construction; the
    # warm start is a nearby configuration (2-10 cm / several degrees away)
    rng = np.random.default_rng(seed)
    ik = _ik(desc, model, arm)
    q_true = random_q(desc, rng)
    T = model.ee_poses(q_true)[arm]
    q_warm = q_true.copy()
    q_warm[ik.cols] = np.clip(q_true[ik.cols] + rng.normal(0, 0.08, 7), ik.lower, ik.upper)
    r = ik.solve(T, q_true, q_warm[ik.cols])
    assert r.converged, r
    q = q_true.copy()
    q[ik.cols] = r.q
    T2 = model.ee_poses(q)[arm]
    assert np.linalg.norm(T2[:3, 3] - T[:3, 3]) < 1e-4
    assert rotation_angle(T2[:3, :3].T @ T[:3, :3]) < 1e-3
    assert np.all(r.q >= ik.lower) and np.all(r.q <= ik.upper)


@settings(max_examples=40, deadline=None)
@given(seed=SEEDS, arm=st.sampled_from(N.ARMS), dist=st.floats(0.0, 3.0))
def test_ik_respects_limits_and_flags_unreachable(desc, model, seed: int, arm: str,
                                                  dist: float) -> None:
    rng = np.random.default_rng(seed)
    ik = _ik(desc, model, arm)
    q0 = random_q(desc, rng)
    T = model.ee_poses(q0)[arm]
    d = rng.normal(size=3)
    w = rng.normal(size=3)
    target = T @ make_T(exp_so3(w / np.linalg.norm(w) * rng.uniform(0, np.pi)),
                        d / np.linalg.norm(d) * dist)
    r = ik.solve(target, q0, q0[ik.cols])
    assert np.all(np.isfinite(r.q))
    assert np.all(r.q >= ik.lower) and np.all(r.q <= ik.upper)
    assert r.iterations <= desc.ik.max_iterations
    q = q0.copy()
    q[ik.cols] = r.q
    T2 = model.ee_poses(q)[arm]
    # the reported residual is the real one, and "converged" means what it says
    assert abs(np.linalg.norm(T2[:3, 3] - target[:3, 3]) - r.pos_err) < 1e-9
    if r.converged:
        assert r.pos_err < desc.ik.converged_pos and r.rot_err < desc.ik.converged_rot
    if dist > 2.0:  # beyond any reach of a 0.93 m arm from its shoulder
        assert not r.converged and r.status == "best_effort" and r.pos_err > 0.5


def test_ik_active_set_uses_the_limit(desc, model) -> None:
    # a target just beyond the straight-elbow reach: the elbow ends at its limit and the
    # solver still gets as close as it can (best effort, small residual, limits held)
    ik = _ik(desc, model, "left")
    q = np.array(desc.home)
    q[ik.cols] = [0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # arm straight ahead, elbow at 0 (< 0.05)
    T = model.ee_poses(q)["left"]
    target = T @ make_T(np.eye(3), np.array([0.0, 0.0, 0.05]))  # 5 cm further along approach
    r = ik.solve(target, q, q[ik.cols])
    assert not r.converged
    assert np.all(r.q <= ik.upper + 1e-12) and np.all(r.q >= ik.lower - 1e-12)
    assert 0.0 < r.pos_err < 0.05


def test_ik_warm_start_converges_fast(desc, model) -> None:
    ik = _ik(desc, model, "right")
    rng = np.random.default_rng(3)
    iters = []
    for _ in range(50):
        q = random_q(desc, rng, spread=0.2)
        T = model.ee_poses(q)["right"]
        dp = rng.normal(size=3)
        dp *= rng.uniform(0.02, 0.05) / np.linalg.norm(dp)
        target = T @ make_T(exp_so3(rng.normal(size=3) * 0.05), dp)
        r = ik.solve(target, q, q[ik.cols])
        if r.converged:
            iters.append(r.iterations)
    assert len(iters) >= 45
    assert np.median(iters) <= 4

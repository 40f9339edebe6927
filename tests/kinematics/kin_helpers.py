"""Helpers shared by the kinematics tests."""

import numpy as np

from xr1_policy_node.kinematics import RobotDescription


def random_q(desc: RobotDescription, rng: np.random.Generator, spread: float = 0.4) -> np.ndarray:
    """A configuration near home (arms perturbed), within limits, base anywhere."""
    q = np.array(desc.home)
    q[:3] = rng.uniform(-2, 2, 3)
    for arm in desc.arms.values():
        idx = desc.indices(arm.joints)
        q[idx] += rng.normal(0.0, spread, len(idx))
    q[desc.index("torso_lift")] = rng.uniform(0.0, 0.3)
    q[desc.index("waist_yaw")] = rng.uniform(-0.5, 0.5)
    lo, hi = np.array(desc.limits.lower), np.array(desc.limits.upper)
    return np.clip(q, lo + 0.02 * np.isfinite(lo), hi - 0.02 * np.isfinite(hi))

"""Turn a joint state given by name (any order, extra names) into a joint_order vector."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .description import RobotDescription


class JointStateError(ValueError):
    """A joint state that cannot be used: missing joints, wrong length, non-finite values."""


JointInput = np.ndarray | Sequence[float] | Mapping[str, float]


def joint_vector(desc: RobotDescription, q: JointInput) -> np.ndarray:
    """(n,) float64 in desc.joint_order from an array in that order or a name -> value mapping.

    Names not in joint_order (mimic joints, other robots' extras) are ignored; a missing or
    non-finite joint raises JointStateError naming it.
    """
    if isinstance(q, Mapping):
        missing = [j for j in desc.joint_order if j not in q]
        if missing:
            raise JointStateError(f"joint state lacks joints {missing}")
        out = np.array([float(q[j]) for j in desc.joint_order])
    else:
        out = np.asarray(q, dtype=np.float64)
        if out.shape != (desc.n,):
            raise JointStateError(f"joint vector has shape {out.shape}, expected ({desc.n},) in "
                                  "robot.yaml joint_order (or pass a name -> value mapping)")
    bad = [desc.joint_order[i] for i in np.flatnonzero(~np.isfinite(out))]
    if bad:
        raise JointStateError(f"joint state has non-finite values for {bad}")
    return out


def joint_vector_from(desc: RobotDescription, names: Sequence[str],
                      values: Sequence[float]) -> np.ndarray:
    """Like joint_vector, from parallel name / value lists (a sensor_msgs/JointState)."""
    if len(names) != len(values):
        raise JointStateError(f"joint state has {len(names)} names but {len(values)} positions")
    if len(set(names)) != len(names):
        raise JointStateError("joint state has duplicate names")
    return joint_vector(desc, dict(zip(names, values, strict=True)))

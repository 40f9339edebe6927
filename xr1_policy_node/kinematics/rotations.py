"""Rotation parametrisations used by the action layouts: axis-angle and 6D (two columns of R).

Plain numpy on 4x4 homogeneous transforms; fast enough for a 30-step chunk and free of
Pinocchio so the codec can be tested on its own.
"""

from __future__ import annotations

import numpy as np

# A rot6d whose columns are this far from unit length is flagged as not normalised (it is still
# usable after Gram-Schmidt); below the degenerate threshold it cannot define a rotation at all.
ROT6D_NORM_TOL = 1e-3
ROT6D_DEGENERATE = 1e-6


class RotationError(ValueError):
    """A rotation that cannot be turned into a proper rotation matrix."""


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rodrigues: axis-angle vector (rad) -> rotation matrix."""
    th = float(np.linalg.norm(w))
    K = skew(w)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + (np.sin(th) / th) * K + ((1.0 - np.cos(th)) / th**2) * K @ K


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> axis-angle vector (rad), angle in [0, pi]."""
    c = np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)
    th = float(np.arccos(c))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-6:
        return 0.5 * v
    if np.pi - th < 1e-4:
        # near pi the antisymmetric part vanishes: read the axis from the symmetric part
        B = 0.5 * (R + np.eye(3))
        k = int(np.argmax(np.diag(B)))
        axis = B[:, k] / np.sqrt(max(B[k, k], 1e-12))
        axis /= np.linalg.norm(axis)
        if axis @ v < 0:
            axis = -axis
        return th * axis
    return th / (2.0 * np.sin(th)) * v


def rot6d_from_matrix(R: np.ndarray) -> np.ndarray:
    """First two columns of R, column-major: (r11, r21, r31, r12, r22, r32)."""
    return np.concatenate([R[:, 0], R[:, 1]])


def matrix_from_rot6d(r: np.ndarray) -> tuple[np.ndarray, bool]:
    """Gram-Schmidt on the two columns. Returns (R, was_normalised).

    was_normalised is False when the input columns were not unit / orthogonal within
    ROT6D_NORM_TOL (the caller reports it); raises RotationError when degenerate.
    """
    a, b = np.asarray(r[:3], dtype=float), np.asarray(r[3:6], dtype=float)
    na = np.linalg.norm(a)
    if not np.isfinite(r).all() or na < ROT6D_DEGENERATE:
        raise RotationError(f"rot6d {np.asarray(r).tolist()}: first column is zero or not finite")
    x = a / na
    b_perp = b - (x @ b) * x
    nb = np.linalg.norm(b_perp)
    if nb < ROT6D_DEGENERATE * max(1.0, np.linalg.norm(b)):
        raise RotationError(f"rot6d {np.asarray(r).tolist()}: columns are parallel or the second "
                            "is zero")
    y = b_perp / nb
    z = np.cross(x, y)
    ok = (abs(na - 1.0) < ROT6D_NORM_TOL and abs(np.linalg.norm(b) - 1.0) < ROT6D_NORM_TOL
          and abs(x @ b) < ROT6D_NORM_TOL)
    return np.column_stack([x, y, z]), ok


def make_T(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def inv_T(T: np.ndarray) -> np.ndarray:
    R, p = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ p)


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix."""
    return float(np.arccos(np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)))

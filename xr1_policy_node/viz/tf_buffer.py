"""The latest transform of every TF frame, composed up to the tree's root (odom), so the viewer
can draw the robot and put the plans (in base_link) where they are in the world."""

from __future__ import annotations

import numpy as np


def homogeneous(t, q_xyzw) -> np.ndarray:
    x, y, z, w = q_xyzw
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    T = np.eye(4)
    T[:3, :3] = [[1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
                 [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
                 [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)]]
    T[:3, 3] = t
    return T


class TfBuffer:
    """child -> (parent, 4x4 pose of child in parent), the newest of each."""

    def __init__(self) -> None:
        self.edges: dict[str, tuple[str, np.ndarray]] = {}
        self._cache: dict[str, tuple[str, np.ndarray]] = {}

    def set(self, parent: str, child: str, T: np.ndarray) -> None:
        self.edges[child] = (parent, T)
        self._cache.clear()

    def in_root(self, frame: str) -> tuple[str, np.ndarray]:
        """(root frame, pose of `frame` in it): the root is the top of `frame`'s chain."""
        if frame in self._cache:
            return self._cache[frame]
        if frame not in self.edges:
            out = (frame, np.eye(4))
        else:
            parent, T = self.edges[frame]
            root, P = self.in_root(parent) if parent != frame else (parent, np.eye(4))
            out = (root, P @ T)
        self._cache[frame] = out
        return out

    def bones(self) -> tuple[list[list[tuple[float, float, float]]], str]:
        """A line from each frame's parent to it, in the root of the first frame's tree (the
        robot drawn by its kinematic tree), and that root."""
        roots: dict[str, list] = {}
        for child, (parent, _) in self.edges.items():
            root, C = self.in_root(child)
            _, P = self.in_root(parent)
            roots.setdefault(root, []).append([tuple(P[:3, 3]), tuple(C[:3, 3])])
        if not roots:
            return [], ""
        root = max(roots, key=lambda r: len(roots[r]))
        return roots[root], root

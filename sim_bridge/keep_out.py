"""The base's keep-out: a safety-scanner stand-in that stops the base short of the table (no ROS).

The sim knows where the table is. In the floor plane the robot's footprint is the base box
(geom `base_body`, turned by base_yaw) and the obstacle is the table's outline (every geom whose
name starts with `table`, its top included: a scanner sees the edge the arms and the chest would
meet, not only the legs). Each control period the commanded base twist is checked against the
footprint's clearance `lookahead` s ahead; a twist that would bring the clearance below
`keep_out` and nearer than now is replaced by zero (a protective stop), one that keeps the
clearance or moves away passes, so a stopped base can always back off. Units: m, s, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

TABLE_PREFIX = "table"  # scene geoms that make the obstacle
BASE_GEOM = "base_body"  # the robot's footprint


def _corners(centre: np.ndarray, half: np.ndarray, yaw: float) -> np.ndarray:
    """(4, 2) corners of a rectangle: centre (2,), half extents (2,), turned by yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * half
    return centre + local @ rot.T


def _vertex_edge(points: np.ndarray, poly: np.ndarray) -> float:
    """Smallest distance from any of points (k, 2) to any edge of poly (m, 2)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a  # (m, 2)
    ap = points[:, None, :] - a[None]  # (k, m, 2)
    u = np.clip(np.einsum("kmi,mi->km", ap, ab) / np.maximum(np.einsum("mi,mi->m", ab, ab),
                                                             1e-12), 0.0, 1.0)
    return float(np.sqrt(np.min(np.sum((ap - u[..., None] * ab) ** 2, axis=-1))))


def _inside(points: np.ndarray, poly: np.ndarray) -> bool:
    """Any of points (k, 2) inside the convex polygon (m, 2), corners counter-clockwise."""
    a, b = poly, np.roll(poly, -1, axis=0)
    cross = ((b[:, 0] - a[:, 0]) * (points[:, None, 1] - a[:, 1])
             - (b[:, 1] - a[:, 1]) * (points[:, None, 0] - a[:, 0]))
    return bool(np.any(np.all(cross >= 0, axis=1)))


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two convex polygons (k, 2), counter-clockwise; 0 when they overlap."""
    if _inside(a, b) or _inside(b, a):
        return 0.0
    return min(_vertex_edge(a, b), _vertex_edge(b, a))


@dataclass(frozen=True)
class Footprint:
    """The base box in the floor plane and the table's outline, read from the compiled scene."""

    base_offset: np.ndarray  # (2,) base box centre in base_link, m
    base_half: np.ndarray  # (2,) half extents, m
    obstacles: tuple[np.ndarray, ...]  # (4, 2) corners per table geom, world

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> Footprint:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, BASE_GEOM)
        if gid < 0 or model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_BOX:
            raise ValueError(f"robot has no box geom {BASE_GEOM!r} for the keep-out")
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        obstacles = []
        for g in range(model.ngeom):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if not name.startswith(TABLE_PREFIX) or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
                continue
            rot = data.geom_xmat[g].reshape(3, 3)
            yaw = math.atan2(rot[1, 0], rot[0, 0])
            obstacles.append(_corners(data.geom_xpos[g][:2].copy(), model.geom_size[g][:2], yaw))
        if not obstacles:
            raise ValueError(f"scene has no box geoms named {TABLE_PREFIX}* for the keep-out")
        # a geom whose outline lies inside another's (the legs under the top) adds nothing
        obstacles = [ob for i, ob in enumerate(obstacles)
                     if not any(j != i and all(_inside(p[None], other) for p in ob)
                                for j, other in enumerate(obstacles))]
        return cls(model.geom_pos[gid][:2].copy(), model.geom_size[gid][:2].copy(),
                   tuple(obstacles))

    def clearance(self, x: float, y: float, yaw: float) -> float:
        """m between the base box at world pose (x, y, yaw) and the nearest table geom."""
        c, s = math.cos(yaw), math.sin(yaw)
        centre = np.array([x, y]) + np.array([[c, -s], [s, c]]) @ self.base_offset
        box = _corners(centre, self.base_half, yaw)
        return min(polygon_distance(box, ob) for ob in self.obstacles)


@dataclass
class KeepOut:
    """Stops base twists that would cross `keep_out` m of clearance; counts and reports them."""

    footprint: Footprint
    keep_out: float  # m of clearance the base keeps from the table
    lookahead: float  # s of the commanded twist checked ahead
    stops: int = 0  # protective stops begun (a run of stopped periods counts once)
    stopped: bool = False  # the last period's twist was stopped
    clearance: float = math.inf  # m, at the last check

    @property
    def _radius(self) -> float:
        fp = self.footprint
        return float(np.linalg.norm(fp.base_offset) + np.linalg.norm(fp.base_half))

    def filter(self, x: float, y: float, yaw: float, vx: float, vy: float,
               wz: float) -> tuple[float, float, float]:
        """The twist to apply at base pose (x, y, yaw): the commanded one, or zero."""
        now = self.footprint.clearance(x, y, yaw)
        self.clearance = now
        moving = vx != 0.0 or vy != 0.0 or wz != 0.0
        stop = False
        # a corner moves at most |v| + r |wz| (r: the box's half diagonal, with its offset)
        reach = self.lookahead * (math.hypot(vx, vy) + self._radius * abs(wz))
        if moving and now - reach < self.keep_out:
            c, s = math.cos(yaw), math.sin(yaw)
            t = self.lookahead
            ahead = self.footprint.clearance(x + t * (c * vx - s * vy), y + t * (s * vx + c * vy),
                                             yaw + t * wz)
            stop = ahead < self.keep_out and ahead < now - 1e-9
        if stop and not self.stopped:
            self.stops += 1
        self.stopped = stop
        return (0.0, 0.0, 0.0) if stop else (vx, vy, wz)

    def report(self) -> dict[str, object]:
        return {"stopped": self.stopped, "clearance": round(self.clearance, 4),
                "keep_out": self.keep_out, "stops": self.stops}

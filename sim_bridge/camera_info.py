"""Pinhole intrinsics of a MuJoCo camera as it renders into a W x H image (no ROS).

MuJoCo draws with a vertical field of view `fovy` and square pixels, the principal point at the
image centre, no distortion. In CameraInfo's (OpenCV's) pixel coordinates the centre of pixel
(u, v) is at (u, v), while OpenGL's image plane spans [0, W] x [0, H] with pixel centres at
i + 0.5, so the centre of the image is at ((W - 1) / 2, (H - 1) / 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def k(self) -> np.ndarray:
        """3x3 camera matrix K (row-major, CameraInfo.k)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, p_optical: np.ndarray) -> np.ndarray:
        """Pixel (u, v) of a point in the camera's optical frame (z forward, x right, y down)."""
        x, y, z = p_optical
        if z <= 0:
            raise ValueError(f"point {p_optical.tolist()} is behind the camera")
        return np.array([self.fx * x / z + self.cx, self.fy * y / z + self.cy])


def camera_intrinsics(model: mujoco.MjModel, camera: str, width: int, height: int) -> Intrinsics:
    """Intrinsics of MJCF camera `camera` rendered at width x height pixels."""
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam < 0:
        raise ValueError(f"scene has no camera {camera!r}, so it has no camera info")
    if width <= 0 or height <= 0:
        raise ValueError(f"camera {camera!r}: image size {width}x{height} must be positive")
    if model.cam_projection[cam] != mujoco.mjtProjection.mjPROJ_PERSPECTIVE:
        raise ValueError(f"camera {camera!r} is orthographic: no pinhole camera info")
    if np.any(model.cam_sensorsize[cam] > 0):  # sensorsize/focal given instead of fovy
        raise ValueError(f"camera {camera!r} uses sensorsize/focal intrinsics; only fovy is supported")
    f = 0.5 * height / math.tan(math.radians(float(model.cam_fovy[cam])) / 2.0)
    return Intrinsics(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

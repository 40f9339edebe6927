"""Offscreen camera rendering on its own thread with its own MjData (no ROS).

Physics never waits for rendering: it posts a `Snapshot` (qpos and mocap poses of one instant)
into a one-slot mailbox and carries on; the render thread draws the newest snapshot. A
snapshot that is replaced before it was drawn is counted as dropped. A GL context belongs to
the thread that made it, so the renderer is created inside the thread.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping

import mujoco
import numpy as np

from sim_bridge.sim import Snapshot


class CameraRenderer:
    """Renders named cameras of a model from snapshots; use from one thread only."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int,
                 cameras: Mapping[str, str], msaa_samples: int | None = None) -> None:
        for key, cam in cameras.items():
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam) < 0:
                raise ValueError(f"scene has no camera '{cam}' (for {key})")
        # the offscreen buffer must hold the image; the scene default is 640x480
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        # Multisampling is most of a software (llvmpipe) render: 4 samples cost 2.5x none.
        # None keeps the scene's own setting, which the shipped policies were trained on.
        if msaa_samples is not None:
            if msaa_samples < 0:
                raise ValueError(f"msaa_samples must be >= 0, got {msaa_samples}")
            model.vis.quality.offsamples = msaa_samples
        self.model = model
        self.cameras = dict(cameras)
        self.data = mujoco.MjData(model)
        self._renderer = mujoco.Renderer(model, height, width)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0

    def render(self, snap: Snapshot) -> dict[str, np.ndarray]:
        """(H, W, 3) uint8 RGB per camera key, of the state in `snap`."""
        d = self.data
        d.qpos[:] = snap.qpos
        d.mocap_pos[:] = snap.mocap_pos
        d.mocap_quat[:] = snap.mocap_quat
        d.time = snap.time
        mujoco.mj_kinematics(self.model, d)  # poses only: cameras need no dynamics
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_camlight(self.model, d)
        out = {}
        for key, cam in self.cameras.items():
            self._renderer.update_scene(d, cam)
            out[key] = self._renderer.render().copy()
        return out

    def close(self) -> None:
        self._renderer.close()


class RenderThread:
    """Draws posted snapshots on a background thread and hands the images to `sink`."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int,
                 cameras: Mapping[str, str],
                 sink: Callable[[Snapshot, dict[str, np.ndarray]], None],
                 msaa_samples: int | None = None) -> None:
        self._args = (model, width, height, dict(cameras), msaa_samples)
        self._sink = sink
        self._cond = threading.Condition()
        self._pending: Snapshot | None = None
        self._stop = False
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.frames = 0
        self.dropped = 0
        self.render_seconds = 0.0  # total wall time spent rendering
        self._thread = threading.Thread(target=self._run, name="sim_render", daemon=True)

    def start(self, timeout: float = 30.0) -> None:
        self._thread.start()
        if not self._ready.wait(timeout):
            raise RuntimeError("camera renderer did not start (is MUJOCO_GL=egl usable?)")
        if self._error is not None:
            raise RuntimeError(f"camera renderer failed to start: {self._error}") from self._error

    def post(self, snap: Snapshot) -> None:
        with self._cond:
            if self._pending is not None:
                self.dropped += 1
            self._pending = snap
            self._cond.notify()

    def stop(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=10.0)

    def _run(self) -> None:
        try:
            renderer = CameraRenderer(*self._args)
        except BaseException as err:  # reported by start(); the thread just ends
            self._error = err
            self._ready.set()
            return
        self._ready.set()
        try:
            while True:
                with self._cond:
                    while self._pending is None and not self._stop:
                        self._cond.wait()
                    if self._stop:
                        return
                    snap, self._pending = self._pending, None
                t0 = time.perf_counter()
                images = renderer.render(snap)
                self.render_seconds += time.perf_counter() - t0
                self.frames += 1
                self._sink(snap, images)
        finally:
            renderer.close()

"""Sim bridge benchmark: real-time factor of physics alone and with three cameras, render times.

RTF = sim seconds per wall second, stepping as fast as possible (no pacing). "with cameras"
renders all three cameras at the given rate (sim time) in the same loop, so every frame is
drawn: the speed the bridge can sustain without dropping frames. "threaded" is the bridge's own
arrangement (render thread, newest snapshot wins). Render time is per frame of one camera and
per set of three. Without a GPU, EGL renders with Mesa's llvmpipe (software, multi-threaded).
"""

from __future__ import annotations

import json
import os
import platform
import time

os.environ.setdefault("MUJOCO_GL", "egl")

from sim_bridge.config import SimConfig  # noqa: E402
from sim_bridge.render import CameraRenderer  # noqa: E402
from sim_bridge.sim import SimCore  # noqa: E402
from xr1_policy_node.kinematics.names import CAMERAS  # noqa: E402


def _rtf(sim: SimCore, seconds: float, renderer: CameraRenderer | None, rate: float) -> float:
    sim.reset()
    period = 1.0 / rate if rate else 0.0
    next_frame = sim.time
    t0 = time.perf_counter()
    steps = round(seconds / sim.control_dt)
    for _ in range(steps):
        sim.step_control()
        if renderer is not None and sim.time + 1e-9 >= next_frame:
            renderer.render(sim.snapshot())
            next_frame += period
    return steps * sim.control_dt / (time.perf_counter() - t0)


def _rtf_threaded(sim: SimCore, seconds: float, rate: float) -> tuple[float, int, int]:
    """The bridge's arrangement: physics posts snapshots, a render thread draws the newest.

    (RTF of physics at full speed, frames drawn, snapshots dropped because the renderer was
    busy): physics is not held up by rendering, frames are dropped instead.
    """
    from sim_bridge.render import RenderThread

    thread = RenderThread(sim.model, 224, 224, CAMERAS, lambda snap, images: None)
    thread.start()
    sim.reset()
    next_frame = sim.time
    t0 = time.perf_counter()
    steps = round(seconds / sim.control_dt)
    for _ in range(steps):
        sim.step_control()
        if sim.time + 1e-9 >= next_frame:
            thread.post(sim.snapshot())
            next_frame += 1.0 / rate
    rtf = steps * sim.control_dt / (time.perf_counter() - t0)
    thread.stop()
    return rtf, thread.frames, thread.dropped


def _render_ms(sim: SimCore, width: int, height: int, frames: int,
               msaa_samples: int | None = None) -> tuple[float, float]:
    """(ms per single-camera frame, ms per three-camera set)."""
    renderer = CameraRenderer(sim.model, width, height, CAMERAS, msaa_samples)
    snap = sim.snapshot()
    renderer.render(snap)  # warm up (GL buffers)
    t0 = time.perf_counter()
    for _ in range(frames):
        renderer.render(snap)
    per_set = (time.perf_counter() - t0) / frames * 1e3
    renderer.close()
    return per_set / 3, per_set


def run() -> dict:
    sim = SimCore(SimConfig(cameras_enabled=False))
    res: dict[str, object] = {"machine": platform.machine(), "mujoco_gl": os.environ["MUJOCO_GL"],
                              "physics_timestep_s": sim.cfg.physics_timestep,
                              "control_rate_hz": sim.cfg.control_rate_hz}
    res["rtf_physics_only"] = _rtf(sim, 20.0, None, 0)
    renderer = CameraRenderer(sim.model, 224, 224, CAMERAS)
    for rate in (15, 30):
        res[f"rtf_3cams_224_{rate}hz"] = _rtf(sim, 6.0, renderer, rate)
    renderer.close()
    rtf, frames, dropped = _rtf_threaded(sim, 10.0, 15)
    res.update(rtf_threaded_3cams_224_15hz=rtf, threaded_frames=frames,
               threaded_frames_dropped=dropped)
    for w, h in ((224, 224), (640, 480)):
        one, three = _render_ms(sim, w, h, 30)
        res[f"render_ms_per_frame_{w}x{h}"] = one
        res[f"render_ms_3cams_{w}x{h}"] = three
    print("sim bridge benchmark (MuJoCo physics + EGL offscreen rendering)")
    print(f"  physics only            RTF {res['rtf_physics_only']:8.1f}x")
    for rate in (15, 30):
        r = res[f"rtf_3cams_224_{rate}hz"]
        print(f"  + 3 cams 224 @ {rate} Hz     RTF {r:8.1f}x   "
              f"({r / res['rtf_physics_only']:.2f} of physics only)")
    print(f"  physics + render thread (as the bridge), 3 cams @ 15 Hz, unpaced: RTF "
          f"{res['rtf_threaded_3cams_224_15hz']:.1f}x, {res['threaded_frames']} frame sets drawn, "
          f"{res['threaded_frames_dropped']} dropped")
    for w, h in ((224, 224), (640, 480)):
        print(f"  render {w}x{h}: {res[f'render_ms_per_frame_{w}x{h}']:.2f} ms/frame, "
              f"{res[f'render_ms_3cams_{w}x{h}']:.2f} ms per 3 cameras")
    # The node tests' bridges render without multisampling (camera_msaa_samples 0); the shipped
    # policies saw the default 4. Both measured here, each in its own renderer.
    for samples in (4, 0):
        _, three = _render_ms(sim, 224, 224, 30, samples)
        res[f"render_ms_3cams_224_msaa{samples}"] = three
    msaa = res["render_ms_3cams_224_msaa4"] / res["render_ms_3cams_224_msaa0"]
    res["render_ratio_msaa4_vs_msaa0"] = msaa
    print(f"  3 cams 224x224: msaa 4 {res['render_ms_3cams_224_msaa4']:.2f} ms, msaa 0 "
          f"{res['render_ms_3cams_224_msaa0']:.2f} ms ({msaa:.2f}x)")
    ratio = res["render_ms_per_frame_640x480"] / res["render_ms_per_frame_224x224"]
    res["render_ratio_640x480_vs_224"] = ratio
    print(f"  640x480 / 224x224 render time: {ratio:.2f}x")
    return res


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))

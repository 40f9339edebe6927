"""MuJoCo stand-in for the xr1 robot: sim core, task, scripted expert and the ROS 2 bridge.

Rendering is headless: MUJOCO_GL defaults to EGL (set it to `osmesa` for software GL) before
anything imports mujoco.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

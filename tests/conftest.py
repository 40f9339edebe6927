"""Test-session environment: isolate ROS traffic and render headless.

Every test that talks ROS (in this process or in subprocesses it starts) inherits these
variables, so parallel runs on one machine never see each other.
"""

import os
import random
import signal

# Localhost-only discovery and a domain of our own (1..100; 0 is everyone's default).
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
if "ROS_DOMAIN_ID" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

# A job started in the background by a non-interactive shell (`make test &`, nohup) inherits
# SIGINT ignored, and so would every process the tests start; they stop their children with
# SIGINT, as Ctrl-C does, and a child that ignored it was only killed after the grace time.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

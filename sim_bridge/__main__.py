"""`python -m sim_bridge --config config/sim.yaml [--seed N] [--speed F] [--no-cameras]
[--expert] [--ros-args ...]`."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--ros-args" in argv:  # everything from --ros-args on is rclpy's
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    else:
        ros_args = []
    parser = argparse.ArgumentParser(prog="python -m sim_bridge", description=__doc__)
    parser.add_argument("--config", default=None, help="params YAML (sim_bridge: ros__parameters)")
    parser.add_argument("--seed", type=int, default=None, help="base seed of the episodes")
    parser.add_argument("--speed", type=float, default=None,
                        help="sim seconds per wall second (0 = as fast as possible)")
    parser.add_argument("--no-cameras", action="store_true", help="do not render cameras")
    parser.add_argument("--expert", action="store_true",
                        help="publish the scripted expert's chunks on /xr1/action_chunk")
    args = parser.parse_args(argv)

    from sim_bridge.config import load_config

    cfg = load_config(args.config)
    changes: dict[str, object] = {}
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.speed is not None:
        changes["speed"] = args.speed
    if args.no_cameras:
        changes["cameras_enabled"] = False
    if args.expert:
        changes["expert_enabled"] = True
    cfg = cfg.replace(**changes)

    from sim_bridge.node import spin

    spin(cfg, ["sim_bridge", *ros_args])
    return 0


if __name__ == "__main__":
    sys.exit(main())

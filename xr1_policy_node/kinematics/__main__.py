"""`python -m xr1_policy_node.kinematics urdf [--robot robot.yaml] [--mjcf SCENE] [--out FILE]`:
write the URDF generated from the robot's MJCF (stdout without --out)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m xr1_policy_node.kinematics", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("urdf", help="URDF generated from the MJCF (for RViz, robot_state_publisher)")
    p.add_argument("--robot", type=Path, default=names.ROBOT_YAML, help="robot.yaml")
    p.add_argument("--mjcf", type=Path, default=None,
                   help="compile this MJCF (e.g. a scene including the robot) instead of robot.yaml's")
    p.add_argument("--out", type=Path, default=None, help="file to write (default: stdout)")
    args = parser.parse_args(argv)

    import mujoco

    from .description import DescriptionError, RobotDescription
    from .urdf import UrdfError, robot_urdf

    try:
        desc = RobotDescription.load(args.robot)
        model = None if args.mjcf is None else mujoco.MjModel.from_xml_path(str(args.mjcf))
        text = robot_urdf(desc, model)
    except (DescriptionError, UrdfError, ValueError, OSError) as err:
        print(f"urdf: {err}", file=sys.stderr)
        return 2
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
        print(f"urdf: wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

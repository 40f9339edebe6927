"""`python -m xr1_policy_node.recording {record,info,recover,plot} ...`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import record_cli


def _info(args: argparse.Namespace) -> int:
    from xr1_msgs_py.bag.reader import inspect

    report = inspect(args.bag)
    print(report.describe())
    return 0 if report.ok else 1


def _recover(args: argparse.Namespace) -> int:
    from xr1_msgs_py.bag.reader import recover

    report = recover(args.bag, args.out)
    print(report.describe())
    print(f"recovered {report.message_count} messages into {args.out}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from .plot import plot_recording

    written = plot_recording(args.bag, args.out, robot_yaml=args.robot, progress=not args.quiet)
    for path in written:
        print(path)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m xr1_policy_node.recording",
                                     description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    record_cli.add_parser(sub)
    p = sub.add_parser("info", help="what a recording holds and how far it is readable")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    p.set_defaults(func=_info)
    p = sub.add_parser("recover", help="rewrite the readable part of a damaged recording")
    p.add_argument("bag", type=Path)
    p.add_argument("--out", type=Path, required=True, help="new bag directory")
    p.set_defaults(func=_recover)
    p = sub.add_parser("plot", help="PNG plots and a one-page summary of a recording")
    p.add_argument("bag", type=Path)
    p.add_argument("--out", type=Path, required=True, help="directory for the PNGs")
    p.add_argument("--robot", type=Path, default=None,
                   help="robot.yaml for end-effector paths (default: the xr1 robot, if present)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_plot)
    argv = sys.argv[1:] if argv is None else list(argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:  # from --ros-args on, the arguments are rclpy's (ros2 launch)
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    args = parser.parse_args(argv)
    args.ros_args = ros_args
    try:
        return args.func(args)
    except (FileNotFoundError, ValueError, OSError) as exc:
        print(f"{parser.prog} {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""`python -m xr1_policy_node.data record|inspect ...`: make and check demonstration bags.

  record  --sim-config checkpoints/sim_small.yaml --seeds 1000:1160 --out data/demos [--workers 2]
  inspect data/demos        (what the dataset reader would use and skip, with reasons)
  export  data/demos --lerobot DIR [--topic-map MAP] [--robot-type NAME]
                            (recordings -> a LeRobotDataset v3.0: data/lerobot_format.py)
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m xr1_policy_node.data", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)
    rec = sub.add_parser("record", help="record scripted-expert episodes into rosbag2 MCAP bags")
    rec.add_argument("--sim-config", default="config/sim.yaml")
    rec.add_argument("--seeds", required=True, help="A:B (range) or a,b,c")
    rec.add_argument("--out", required=True)
    rec.add_argument("--noise", type=float, default=0.005, help="EE offset std on executed chunks, m")
    rec.add_argument("--expert", choices=("markov", "linear", "min_jerk"), default="markov",
                     help="markov: every chunk from the measured state (the default); linear: "
                          "constant-speed segments on the clock; min_jerk: the sim's expert")
    rec.add_argument("--max-frames", type=int, default=0,
                     help="stop each episode after this many camera frames (0: the whole "
                          "episode); e.g. 1 for first frames only, to probe the cube choice")
    rec.add_argument("--all-targets", action="store_true",
                     help="record every scene once per cube (demo_<seed>_<colour>), so the "
                          "instruction alone decides which")
    rec.add_argument("--no-chunk-topic", action="store_true",
                     help="leave the expert's /xr1/action_chunk out of the bags: only the "
                          "bridge's topics, as a teleoperator records (train with --topic-map)")
    rec.add_argument("--workers", type=int, default=1,
                     help="recording processes, each on its own ROS_DOMAIN_ID (one per core)")
    ins = sub.add_parser("inspect", help="read bags as the dataset reader does; report skips")
    ins.add_argument("paths", nargs="+")
    ins.add_argument("--topic-map", default="", help="read any ROS 2 bag through this topic map")
    exp = sub.add_parser("export", help="recordings -> a LeRobotDataset v3.0 directory")
    exp.add_argument("paths", nargs="+")
    exp.add_argument("--lerobot", required=True, help="the dataset directory to write (new or empty)")
    exp.add_argument("--topic-map", default="",
                     help="read any ROS 2 bag through this topic map (default: xr1's demo bags)")
    exp.add_argument("--robot-type", default="xr1_bimanual", help="info.json's robot_type")
    exp.add_argument("--include-failed", action="store_true",
                     help="also export episodes whose /sim/milestones says not placed")
    args = parser.parse_args(argv)

    if args.cmd == "record":  # the sim in the loop: xr1_policy_node/sim_loop/record.py
        from xr1_policy_node.sim_loop.record import record_command

        return record_command(args)
    from .reader import DatasetError, ReaderOptions, read_demos

    opt = ReaderOptions(topic_map=args.topic_map, **({"require_success": not args.include_failed}
                                                      if args.cmd == "export" else {}))
    try:
        if args.cmd == "export":
            from .lerobot_format import LeRobotFormatError

            try:
                report = export_lerobot(args.paths, args.lerobot, opt, args.robot_type)
            except LeRobotFormatError as e:
                print(f"error: {e}", file=sys.stderr)
                return 2
            print(json.dumps(report, indent=2))
            return 0
        demos = read_demos(args.paths, progress=True, keep=False, opt=opt)
    except DatasetError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(demos.report(), indent=2))
    return 0


def export_lerobot(paths: list[str], out: str, opt, robot_type: str = "") -> dict:
    """Recordings -> a LeRobot v3.0 dataset, one episode in memory at a time; the reader's
    report (skips with their reasons) with the dataset's totals. DatasetError when no
    recording is usable (nothing is written then)."""
    from xr1_policy_node.kinematics.description import RobotDescription

    from .lerobot_format import DatasetWriter, series_of
    from .reader import DEFAULT_ROBOT, read_demos

    names = list(RobotDescription.load(DEFAULT_ROBOT).joint_order)
    with DatasetWriter(out, names, robot_type) as writer:
        demos = read_demos(paths, DEFAULT_ROBOT, opt, progress=True, keep=False,
                           each=lambda e: writer.add(series_of(e)))
        info = writer.close()
    return {**demos.report(), "lerobot": out, "episodes": info["total_episodes"],
            "frames": info["total_frames"], "fps": info["fps"]}


if __name__ == "__main__":
    sys.exit(main())

"""`python -m xr1_policy_node.data record|inspect ...`: make and check demonstration bags.

  record  --sim-config checkpoints/sim_small.yaml --seeds 1000:1160 --out data/demos [--workers 2]
  inspect data/demos        (what the dataset reader would use and skip, with reasons)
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
    rec.add_argument("--workers", type=int, default=1,
                     help="recording processes, each on its own ROS_DOMAIN_ID (one per core)")
    ins = sub.add_parser("inspect", help="read bags as the dataset reader does; report skips")
    ins.add_argument("paths", nargs="+")
    args = parser.parse_args(argv)

    if args.cmd == "record":  # the sim in the loop: xr1_policy_node/sim_loop/record.py
        from xr1_policy_node.sim_loop.record import record_command

        return record_command(args)
    from .reader import read_demos

    demos = read_demos(args.paths, progress=True, keep=False)
    print(json.dumps(demos.report(), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`python -m xr1_policy_node.data record|inspect ...`: make and check demonstration bags.

  record  --sim-config checkpoints/sim_small.yaml --seeds 1000:1160 --out data/demos [--workers 2]
  inspect data/demos        (what the dataset reader would use and skip, with reasons)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from xr1_policy_node.eval.run import parse_seeds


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

    if args.cmd == "record" and args.workers > 1:
        return _record_in_parallel(args)
    if args.cmd == "record":
        from sim_bridge.config import load_config

        from .record import DemoOptions, record_demos

        results = record_demos(load_config(args.sim_config), list(parse_seeds(args.seeds)), args.out,
                               DemoOptions(noise_m=args.noise, expert=args.expert,
                                           max_frames=args.max_frames),
                               all_targets=args.all_targets)
        ok = sum(r.success for r in results)
        print(f"recorded {len(results)} episodes into {args.out}: {ok} succeeded, "
              f"{sum(r.dropped for r in results)} messages dropped")
        return 0
    from .reader import read_demos

    demos = read_demos(args.paths, progress=True, keep=False)
    print(json.dumps(demos.report(), indent=2))
    return 0


def _record_in_parallel(args) -> int:
    """Split the seeds over `workers` child recorders. Each gets a domain id of its own: the
    driver and recorder of one process use the bridge's topic names, so two recorders on one
    domain would record each other's frames. A bag depends only on its seed, so the result is
    the same as one process recording them all."""
    seeds = list(parse_seeds(args.seeds))
    parts = [seeds[i::args.workers] for i in range(args.workers)]
    base = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    procs = []
    for i, part in enumerate(p for p in parts if p):
        cmd = ["record", "--sim-config", args.sim_config, "--seeds", ",".join(map(str, part)),
               "--out", args.out, "--noise", repr(args.noise), "--expert", args.expert,
               "--max-frames", str(args.max_frames), *(["--all-targets"] if args.all_targets else [])]
        env = dict(os.environ, ROS_DOMAIN_ID=str((base + 1 + i) % 100))
        procs.append(subprocess.Popen([sys.executable, "-m", "xr1_policy_node.data", *cmd], env=env))
    codes = [p.wait() for p in procs]
    return max(codes)


if __name__ == "__main__":
    sys.exit(main())

"""`python -m xr1_policy_node.eval --checkpoint DIR [--seeds 0:20] [--speed 1] [--out DIR]`.

Runs K seeded episodes with the sim bridge and the unchanged policy node as processes, prints
the success rate, the progress by milestone (reached, grasped, lifted, placed) and the node's
latency figures as a table, and writes OUT/eval.json, OUT/eval.md and OUT/eval.png.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    from xr1_policy_node import served
    from xr1_policy_node.harness import exit_on_signals

    from .run import EvalOptions, evaluate, parse_seeds, table, write_outputs

    exit_on_signals()  # SIGTERM stops the bridge and node too, as Ctrl-C does

    p = argparse.ArgumentParser(prog="python -m xr1_policy_node.eval", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", default=served.CHECKPOINT, help="default: %(default)s")
    p.add_argument("--sim-config", default=served.SIM_CONFIG, help="default: %(default)s")
    p.add_argument("--node-config", default=served.NODE_CONFIG, help="default: %(default)s")
    p.add_argument("--seeds", default="0:20",
                   help="A:B or a,b,c (held out: the demos used seeds 3000+ and 20000+)")
    p.add_argument("--speed", type=float, default=1.0, help="sim seconds per wall second")
    p.add_argument("--episode-s", type=float, default=25.0, help="sim s before an episode fails")
    p.add_argument("--phrasings", default="", choices=("", "canonical", "train", "heldout", "all"),
                   help="instruction wording set (default: the sim config's)")
    p.add_argument("--out", default="build/eval")
    args = p.parse_args(argv)
    opt = EvalOptions(checkpoint=args.checkpoint, sim_config=args.sim_config,
                      node_config=args.node_config, seeds=parse_seeds(args.seeds), speed=args.speed,
                      episode_s=args.episode_s, log_dir=f"{args.out}/logs",
                      phrasings=args.phrasings)
    outcomes = evaluate(opt)
    summary = write_outputs(outcomes, args.out)
    print(table(outcomes, summary))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())

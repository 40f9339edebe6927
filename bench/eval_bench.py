"""Closed-loop evaluation bench: the committed checkpoint (checkpoints/xr1-small), served by the
unchanged policy node, against the sim bridge on 20 held-out seeds (training used 1000+).

Prints the success rate, the progress by milestone and the node's latency figures (the same as
`make eval`, which also writes the table and PNG). XR1_EVAL_SPEED sets the sim speed (sim s
per wall s, default 2: 20 episodes in about 3 minutes); XR1_EVAL_SEEDS e.g. "0:20".
"""

from __future__ import annotations

import os
import time

from xr1_policy_node.eval.__main__ import _seeds
from xr1_policy_node.eval.run import EvalOptions, evaluate, summarise, table


def run() -> dict:
    speed = float(os.environ.get("XR1_EVAL_SPEED", "2.0"))
    seeds = _seeds(os.environ.get("XR1_EVAL_SEEDS", "0:20"))
    t0 = time.monotonic()
    outcomes = evaluate(EvalOptions(checkpoint="checkpoints/xr1-small", seeds=seeds, speed=speed,
                                    log_dir="build/eval_bench/logs"), progress=False)
    s = summarise(outcomes)
    print(table(outcomes, s))
    out = {"episodes": s["episodes"], "sim_speed": speed, "wall_s": time.monotonic() - t0,
           "success_rate": s["success_rate"], "mean_time_to_success_s": s["mean_time_to_success_s"],
           **{f"progress_{k}": v for k, v in s["progress"].items()},
           **{f"success_{k}": v for k, v in s["by_target"].items()},
           **{k: s[k] for k in ("inference_latency_p50_ms", "inference_latency_p99_ms",
                                "end_to_end_latency_p50_ms", "end_to_end_latency_p99_ms")}}
    print(out)
    return out


if __name__ == "__main__":
    run()

"""Two (or more) robots served by one fleet inference node, sim in the loop (#18 item 5).

`python -m xr1_policy_node.eval.fleet --checkpoint DIR --robots 2 --seeds 0:4`

Starts one sim bridge and one executor per namespace (/robot1, /robot2, ...), one fleet node
(`--role fleet`) with the checkpoint serving all of them, and runs rounds: in each, every robot
is reset to its own seed (the seeds are dealt out in order, so the robots get different scenes)
with its own target cube (`--targets red,green`: robot1 red, robot2 green, so the instructions
differ) and instructed at once, and the round ends when every robot has placed its
cube or the episode time runs out. Prints one line per robot and round, and the success count.

The fleet node and the executors run on the wall clock and stamp chunks on receipt (as in
tests/node/test_fleet_sim.py): the bridges keep their own /robotN/clock, and one inference
node cannot follow several sim clocks. So run it at speed 1 on a machine that keeps up.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from xr1_policy_node import served
from xr1_policy_node.harness import Children

from .run import MILESTONES, ROOT, _Monitor, _wait, parse_seeds, run_episodes

WALL = ("--set", "use_sim_time=false", "--set", "time_base=receive")
INFERENCE_STATUS = "xr1/inference/status"  # the fleet node's per-robot status, remapped here


@dataclass(frozen=True)
class FleetEvalOptions:
    checkpoint: str = served.CHECKPOINT
    sim_config: str = served.SIM_CONFIG
    node_config: str = served.NODE_CONFIG
    robots: int = 2
    seeds: tuple[int, ...] = (0, 1)  # dealt out: round r gives robot i seeds[r * robots + i]
    targets: tuple[str, ...] = ("red", "green")  # robot i names targets[i % len]; (): the seed's
    episode_s: float = 25.0  # sim s per episode before it counts as failed
    settle_s: float = 0.3
    camera_side: int = 224  # the bridges' camera width and height (the node is told the same)
    camera_rate_hz: float = 15.0
    startup_timeout_s: float = 240.0
    log_dir: str = "build/eval_fleet/logs"

    def namespaces(self) -> list[str]:
        return [f"/robot{i + 1}" for i in range(self.robots)]


def evaluate_fleet(opt: FleetEvalOptions) -> list[dict]:
    if opt.robots < 1 or len(opt.seeds) % opt.robots:
        raise ValueError(f"{len(opt.seeds)} seeds do not deal out evenly to {opt.robots} robots")
    py = sys.executable
    cams = ["-p", f"camera_width:={opt.camera_side}", "-p", f"camera_height:={opt.camera_side}",
            "-p", f"camera_rate_hz:={opt.camera_rate_hz}"]
    size = ("--set", f"image_width={opt.camera_side}", "--set", f"image_height={opt.camera_side}")
    procs = Children(ROOT / opt.log_dir, env={"OMP_NUM_THREADS": "1"})
    names = opt.namespaces()
    for ns, seed in zip(names, opt.seeds, strict=False):
        remap = ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]
        procs.start(f"bridge{ns[-1]}", [py, "-m", "sim_bridge", "--config", opt.sim_config,
                                        "--seed", str(seed), "--ros-args", *cams, *remap])
        procs.start(f"executor{ns[-1]}", [py, "-m", "xr1_policy_node", "--config",
                                          opt.node_config, "--role", "executor", *WALL, *size,
                                          "--ros-args", *remap])
    robots = "[" + ", ".join(ns.strip("/") for ns in names) + "]"
    procs.start("fleet", [py, "-m", "xr1_policy_node", "--config", opt.node_config,
                          "--role", "fleet", "--set", f"robots={robots}", "--checkpoint",
                          str(opt.checkpoint), *WALL, *size, "--ros-args",
                          *[a for ns in names
                            for a in ("-r", f"{ns}/xr1/status:={ns}/{INFERENCE_STATUS}")]])
    mons = {ns: _Monitor(ns, INFERENCE_STATUS) for ns in names}
    results: list[dict] = []
    try:
        _wait(lambda: all(m.get("task") and m.get("status") is not None for m in mons.values()),
              opt.startup_timeout_s, "every bridge's sim/task and the fleet's status", procs)
        # Warm-up, not scored: the first inference of a fresh process takes many seconds
        # (measured: 19 s on this 2-core machine), which would eat the first round's time.
        for m in mons.values():
            m.instruct(m.get("task")["instruction"])
        _wait(lambda: all(m.get("status").chunks_received >= 1 for m in mons.values()),
              opt.startup_timeout_s, "a first chunk for every robot (warm-up)", procs)
        targets = ({ns: opt.targets[i % len(opt.targets)] for i, ns in enumerate(names)}
                   if opt.targets else {})
        for r in range(len(opt.seeds) // opt.robots):
            seeds = dict(zip(names, opt.seeds[r * opt.robots:(r + 1) * opt.robots], strict=True))
            outcomes = run_episodes(mons, seeds, targets, opt.episode_s, opt.settle_s, 1.0, procs)
            for ns, o in outcomes.items():
                row = {"robot": ns, "seed": o.seed, "instruction": o.instruction,
                       "success": o.success, "sim_time": o.sim_time,
                       "milestones": [k for k in MILESTONES if o.milestones[k]]}
                results.append(row)
                print(f"[fleet eval] round {r} {ns} seed {o.seed:3d} "
                      f"{'SUCCESS' if o.success else 'fail   '} {o.sim_time:5.1f} s  "
                      f"{o.instruction!r}  milestones {row['milestones']}", flush=True)
    finally:
        for m in mons.values():
            m.close()
        procs.stop_all()
    return results


def main(argv: list[str] | None = None) -> int:
    from xr1_policy_node.harness import exit_on_signals

    exit_on_signals()
    p = argparse.ArgumentParser(prog="python -m xr1_policy_node.eval.fleet",
                                description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default=FleetEvalOptions.checkpoint)
    p.add_argument("--sim-config", default=FleetEvalOptions.sim_config)
    p.add_argument("--node-config", default=FleetEvalOptions.node_config)
    p.add_argument("--robots", type=int, default=2)
    p.add_argument("--seeds", default="0:2", help="A:B or a,b,c, dealt out to the robots in order")
    p.add_argument("--targets", default="red,green",
                   help="cube colours dealt to the robots in order; '' for each seed's own")
    p.add_argument("--episode-s", type=float, default=FleetEvalOptions.episode_s)
    p.add_argument("--camera-side", type=int, default=FleetEvalOptions.camera_side)
    p.add_argument("--camera-rate-hz", type=float, default=FleetEvalOptions.camera_rate_hz)
    p.add_argument("--out", default="build/eval_fleet")
    a = p.parse_args(argv)
    opt = FleetEvalOptions(a.checkpoint, a.sim_config, a.node_config, a.robots,
                           parse_seeds(a.seeds), tuple(t for t in a.targets.split(",") if t),
                           a.episode_s, camera_side=a.camera_side,
                           camera_rate_hz=a.camera_rate_hz, log_dir=f"{a.out}/logs")
    rows = evaluate_fleet(opt)
    ok = sum(r["success"] for r in rows)
    summary = {"episodes": len(rows), "success": ok, "robots": opt.robots,
               "camera_side": opt.camera_side, "camera_rate_hz": opt.camera_rate_hz}
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "fleet_eval.json").write_text(json.dumps({"summary": summary, "episodes": rows},
                                                            indent=2) + "\n")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())

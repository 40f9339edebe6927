"""Split mode in real time: the bridge's expert for the sim config's task (ScriptedExpert, or
HandoverExpert for `task: handover`) -> /xr1/action_chunk -> the policy node (executor role) ->
the sim, over DDS on sim time, on N seeded episodes of one bridge.

Not a `*_bench.py` (it takes minutes):
`python bench/expert_split.py [--sim-config config/sim.yaml] [--episodes N] [--speed S]`.
Prints each episode's milestones (the latched /sim/milestones at its end), its wall time and the
sim's real-time factor, then the node's chunk counters. The success rates over many seeds are
lock step's: `make eval-expert` (pick and place), `make eval-whole` (handover).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

from xr1_policy_node.harness import Children, SpinningNode

PY = sys.executable
MILESTONES = ("arrived", "reached", "grasped", "lifted", "both_held", "handed_over", "placed")


class _Listener(SpinningNode):
    """The latched task and milestones, the sim's stats and the executor's status."""

    def __init__(self) -> None:
        from std_msgs.msg import String
        from xr1_msgs.msg import PolicyStatus

        from xr1_msgs_py import qos, topics

        super().__init__("xr1_expert_split")
        self.lock = threading.Lock()
        self.latest: dict = {"milestones": None, "task": None, "stats": {}, "status": None}
        sub = self.node.create_subscription
        sub(String, "/sim/stats", self._json("stats"), 10)
        sub(String, "/sim/milestones", self._json("milestones"), qos.LATCHED_QOS)
        sub(String, "/" + topics.SIM_TASK, self._json("task"), qos.LATCHED_QOS)
        sub(PolicyStatus, topics.STATUS, lambda m: self._set("status", m), qos.STATUS_QOS)
        self.reset = self.node.create_publisher(String, "/sim/reset", 10)
        self.start()

    def _json(self, key: str):
        return lambda m: self._set(key, json.loads(m.data))

    def _set(self, key: str, value) -> None:
        with self.lock:
            self.latest[key] = value

    def forget(self, key: str) -> None:
        self._set(key, None)

    def get(self, key: str):
        with self.lock:
            return self.latest[key]

    def placed(self, seed: int) -> bool:
        m, task = self.get("milestones"), self.get("task")
        return bool(m and m.get("placed") and task and task.get("seed") == seed)


def run(sim_config: str = "config/sim.yaml", n: int = 2, speed: float = 1.0,
        timeout_s: float = 300.0) -> dict:
    from std_msgs.msg import String

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    work = Path(tempfile.mkdtemp(prefix="xr1_expert_split_"))
    procs = Children(work)
    # No cameras: the expert reads the sim state and the executor role takes no images.
    procs.start("bridge", [PY, "-m", "sim_bridge", "--config", sim_config, "--speed",
                           str(speed), "--no-cameras", "--expert"])
    procs.start("node", [PY, "-m", "xr1_policy_node", "--config", "config/node.yaml",
                         "--role", "executor"])
    ears = _Listener()
    episodes = []
    try:
        end = time.monotonic() + 120
        while (ears.get("status") is None or ears.reset.get_subscription_count() == 0) \
                and time.monotonic() < end:
            procs.check_alive("the executor's first status")
            time.sleep(0.2)
        for seed in range(n):
            t0 = time.monotonic()
            ears.forget("milestones")  # the last episode's stay latched until the reset's arrive
            ears.reset.publish(String(data=json.dumps({"seed": seed})))
            while time.monotonic() - t0 < timeout_s and not ears.placed(seed):
                time.sleep(0.1)
            m, task, stats = ears.get("milestones") or {}, ears.get("task") or {}, ears.get("stats")
            ep = {"seed": seed, "target": task.get("target"), "side": task.get("side"),
                  "success": ears.placed(seed), "wall_s": round(time.monotonic() - t0, 1),
                  "success_at_sim_s": m.get("first_success_time"),
                  "milestones": [k for k in MILESTONES if m.get(k)],
                  "real_time_factor": stats.get("real_time_factor"),
                  "keep_out_stops": stats.get("keep_out_stops")}
            episodes.append(ep)
            print(json.dumps(ep), flush=True)
    finally:
        s = ears.get("status")
        procs.stop_all()
        ears.close()
    out = {"sim_config": sim_config, "episodes": n,
           "successes": sum(e["success"] for e in episodes), "speed": speed,
           "chunks_received": s.chunks_received if s else 0,
           "chunks_dropped": s.chunks_dropped if s else 0,
           "actions_dropped": s.actions_dropped if s else 0, "logs": str(work)}
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-config", default="config/sim.yaml")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--speed", type=float, default=1.0, help="sim speed (real-time factor)")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall s per episode")
    a = ap.parse_args()
    run(a.sim_config, a.episodes, a.speed, a.timeout)

"""Split mode in real time on the handover task: the bridge's HandoverExpert (config/sim_whole.yaml)
-> /xr1/action_chunk -> the policy node (executor role) -> the sim, over DDS on sim time.

Not a `*_bench.py` (it takes minutes): `python bench/whole_expert_split.py [N] [SPEED]`, N seeded
episodes (default 2; seeds 0..N-1 in one bridge, so episode k draws (k, k + 1)), each given
300 s of wall time. Prints each
episode's milestones (the latched /sim/milestones at its end), its wall time and the node's
chunk counters. The 40-seed figure is lock step: `make eval-whole`.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

from xr1_policy_node.harness import Children

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
MILESTONES = ("arrived", "grasped", "both_held", "handed_over", "placed")


def run(n: int = 2, speed: float = 1.0, timeout_s: float = 300.0) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
    from xr1_msgs.msg import PolicyStatus

    from xr1_msgs_py import qos, topics

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    work = Path(tempfile.mkdtemp(prefix="xr1_whole_split_"))
    procs = Children(work)
    procs.start("bridge", [PY, "-m", "sim_bridge", "--config", "config/sim_whole.yaml", "--speed",
                           str(speed), "--no-cameras", "--expert"])
    procs.start("node", [PY, "-m", "xr1_policy_node", "--config", "config/node.yaml",
                         "--role", "executor"])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nd = rclpy.create_node("xr1_whole_split", context=ctx)
    state: dict = {"milestones": None, "status": None, "task": None, "stats": {}}
    nd.create_subscription(String, "/sim/stats", lambda m: state.update(stats=json.loads(m.data)),
                           10)
    nd.create_subscription(String, "/sim/milestones",
                           lambda m: state.update(milestones=json.loads(m.data)), qos.LATCHED_QOS)
    nd.create_subscription(String, "/sim/task", lambda m: state.update(task=json.loads(m.data)),
                           qos.LATCHED_QOS)
    nd.create_subscription(PolicyStatus, topics.STATUS, lambda m: state.update(status=m),
                           qos.STATUS_QOS)
    reset = nd.create_publisher(String, "/sim/reset", 10)
    exe = SingleThreadedExecutor(context=ctx)
    exe.add_node(nd)
    th = threading.Thread(target=lambda: [exe.spin_once(timeout_sec=0.05) for _ in iter(
        lambda: ctx.ok(), False)], daemon=True)
    th.start()
    episodes = []
    try:
        end = time.monotonic() + 120
        while (state["status"] is None or reset.get_subscription_count() == 0) \
                and time.monotonic() < end:
            time.sleep(0.2)
        for seed in range(n):
            state["milestones"] = None
            t0 = time.monotonic()
            reset.publish(String(data=json.dumps({"seed": seed})))
            while time.monotonic() - t0 < timeout_s:
                m = state["milestones"]
                if m is not None and m.get("placed") and state["task"]["seed"] == seed:
                    break
                time.sleep(0.1)
            m = state["milestones"] or {}
            ep = {"seed": seed, "side": (state["task"] or {}).get("side"),
                  "success": bool(m.get("placed")), "wall_s": round(time.monotonic() - t0, 1),
                  "success_at_sim_s": m.get("first_success_time"),
                  "milestones": [k for k in MILESTONES if m.get(k)],
                  "real_time_factor": state["stats"].get("real_time_factor"),
                  "keep_out_stops": state["stats"].get("keep_out_stops")}
            episodes.append(ep)
            print(json.dumps(ep), flush=True)
    finally:
        s = state["status"]
        procs.stop_all()
        nd.destroy_node()
        ctx.try_shutdown()
    out = {"episodes": n, "successes": sum(e["success"] for e in episodes), "speed": speed,
           "chunks_received": s.chunks_received if s else 0,
           "chunks_dropped": s.chunks_dropped if s else 0,
           "actions_dropped": s.actions_dropped if s else 0, "logs": str(work)}
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    run(int(sys.argv[1]) if len(sys.argv) > 1 else 2,
        float(sys.argv[2]) if len(sys.argv) > 2 else 1.0)

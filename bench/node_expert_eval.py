"""Split-mode evaluation: the bridge's scripted expert -> /xr1/action_chunk -> the policy node
(executor role) -> the sim, on N seeded pick-and-place episodes (default 20).

Not a `*_bench.py` (it takes minutes): run `python bench/node_expert_eval.py [N]`. The CI test
(tests/node/test_node_sim.py) runs the same 20 seeds.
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


def run(n: int = 20, speed: float = 2.0) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Bool, String
    from xr1_msgs.msg import PolicyStatus

    from xr1_msgs_py import qos, topics

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    work = Path(tempfile.mkdtemp(prefix="xr1_expert_eval_"))
    procs = Children(work)
    procs.start("bridge", [PY, "-m", "sim_bridge", "--config", "config/sim.yaml", "--speed",
                           str(speed), "--ros-args", "-p", "expert_enabled:=true"])
    procs.start("node", [PY, "-m", "xr1_policy_node", "--config", "config/node.yaml",
                         "--role", "executor"])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nd = rclpy.create_node("xr1_expert_eval", context=ctx)
    state: dict = {"success": None, "status": None}
    latched = qos.LATCHED_QOS
    nd.create_subscription(Bool, "/sim/success", lambda m: state.update(success=m.data), latched)
    nd.create_subscription(PolicyStatus, topics.STATUS, lambda m: state.update(status=m),
                           qos.STATUS_QOS)
    reset = nd.create_publisher(String, "/sim/reset", 10)
    exe = SingleThreadedExecutor(context=ctx)
    exe.add_node(nd)
    th = threading.Thread(target=lambda: [exe.spin_once(timeout_sec=0.05) for _ in iter(
        lambda: ctx.ok(), False)], daemon=True)
    th.start()
    results, durations = [], []
    try:
        end = time.monotonic() + 120
        while (state["status"] is None or reset.get_subscription_count() == 0) \
                and time.monotonic() < end:
            time.sleep(0.2)
        for seed in range(n):
            state["success"] = None
            t0 = time.monotonic()
            reset.publish(String(data=json.dumps({"seed": seed})))
            ok = False
            while time.monotonic() - t0 < 90:
                if state["success"] is True:
                    ok = True
                    break
                time.sleep(0.1)
            results.append(ok)
            durations.append(time.monotonic() - t0)
            print(f"episode seed {seed}: {'success' if ok else 'FAIL'} "
                  f"({durations[-1]:.1f} s wall)", flush=True)
    finally:
        s = state["status"]
        procs.stop_all()
        nd.destroy_node()
        ctx.try_shutdown()
    out = {"episodes": n, "successes": sum(results), "success_rate": sum(results) / max(n, 1),
           "mean_episode_wall_s": sum(durations) / max(len(durations), 1),
           "chunks_received": s.chunks_received if s else 0,
           "chunks_dropped": s.chunks_dropped if s else 0,
           "actions_dropped": s.actions_dropped if s else 0, "logs": str(work)}
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    run(int(sys.argv[1]) if len(sys.argv) > 1 else 20)

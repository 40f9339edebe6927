"""Policy node benchmark: end-to-end latency, control-period jitter, commands lost.

Runs the sim bridge and the policy node (tiny random checkpoint) as real processes, three
ways, side by side: the node idle (no inference), running with the inference worker in its
own process (the default), and running with the worker as a thread of the node (GIL shared
with the 100 Hz timer). The node runs on the wall clock here (use_sim_time false, time_base
receive), so its timer is its own and not paced by the bridge's /clock; "image stamp" is
then the image's receive time in the node. Figures are printed, never asserted.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
WINDOW_S = float(os.environ.get("XR1_NODE_BENCH_WINDOW_S", "20"))


class _Probe:
    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from trajectory_msgs.msg import JointTrajectory
        from xr1_msgs.msg import PolicyStatus

        from xr1_msgs_py import qos, topics

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("xr1_node_bench_probe", context=self.ctx)
        self.cmd_times: list[float] = []
        self.status_time = 0.0
        self.status = None
        self.diag: dict[str, str] = {}
        self.lock = threading.Lock()
        self.node.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY, self._cmd,
                                      qos.COMMAND_QOS)
        self.node.create_subscription(PolicyStatus, topics.STATUS, self._status, qos.STATUS_QOS)
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._diag,
                                      qos.DIAGNOSTICS_QOS)
        self.exe = SingleThreadedExecutor(context=self.ctx)
        self.exe.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.ctx.ok():
            try:
                self.exe.spin_once(timeout_sec=0.05)
            except Exception:
                return

    def _cmd(self, _m) -> None:
        with self.lock:
            self.cmd_times.append(time.monotonic())

    def _status(self, m) -> None:
        self.status, self.status_time = m, time.monotonic()

    def _diag(self, m) -> None:
        if m.status:
            self.diag = {kv.key: kv.value for kv in m.status[0].values}

    def close(self) -> None:
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _start(args: list[str], log: Path) -> subprocess.Popen:
    f = open(log, "w")  # noqa: SIM115 - closed with the process
    return subprocess.Popen(args, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _wait(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.1)
    return False


def _run_case(name: str, ckpt: str, worker: str, instruct: bool, work: Path, probe: _Probe
              ) -> dict:
    node = _start([PY, "-m", "xr1_policy_node", "--config", "config/node.yaml",
                   "--checkpoint", ckpt, "--set", f"worker={worker}",
                   "--set", "use_sim_time=false", "--set", "time_base=receive"],
                  work / f"node_{name}.log")
    try:
        probe.status = None
        if not _wait(lambda: probe.status is not None and probe.status.commands_published > 50,
                     120):
            return {f"{name}.error": "node did not come up"}
        if instruct:
            subprocess.run([PY, "-m", "xr1_msgs_py", "topic", "pub", "/instruction",
                            "std_msgs/msg/String", "{data: 'pick up the red cube'}", "--once"],
                           cwd=ROOT, check=True, timeout=60)
            _wait(lambda: probe.status.chunks_received >= 2, 60)
        s0, t0 = probe.status, probe.status_time
        with probe.lock:
            probe.cmd_times.clear()
        time.sleep(WINDOW_S)
        s1, t1 = probe.status, probe.status_time
        with probe.lock:
            times = np.array(probe.cmd_times)
        d = probe.diag
    finally:
        _stop(node)
    # Commands lost: published between two status messages (the node's own counter) minus
    # those the probe received between their arrivals (+-1 for ordering at the edges).
    published = s1.commands_published - s0.commands_published
    received = int(np.sum((times > t0) & (times <= t1)))
    period = np.diff(times) if len(times) > 2 else np.array([np.nan])

    def f(key: str) -> float:
        try:
            return float(d.get(key, "nan"))
        except ValueError:
            return float("nan")

    return {
        f"{name}.control_period_p50_ms": 1e3 * f("control_period_p50"),
        f"{name}.control_period_p99_ms": 1e3 * f("control_period_p99"),
        f"{name}.control_period_max_ms": 1e3 * f("control_period_max"),
        f"{name}.received_period_p99_ms": float(1e3 * np.percentile(period, 99)),
        f"{name}.commands_published": int(published),
        f"{name}.commands_received": int(received),
        f"{name}.commands_lost": int(max(0, published - received)),
        f"{name}.chunks_received": int(s1.chunks_received - s0.chunks_received),
        f"{name}.inference_p50_ms": 1e3 * s1.inference_latency_p50,
        f"{name}.end_to_end_p50_ms": 1e3 * s1.end_to_end_latency_p50,
        f"{name}.end_to_end_p99_ms": 1e3 * s1.end_to_end_latency_p99,
        f"{name}.mode": s1.mode_name,
        f"{name}.faults": ",".join(s1.faults),
    }


def run() -> dict:
    work = Path(tempfile.mkdtemp(prefix="xr1_node_bench_"))
    ckpt = str(work / "tiny")
    from xr1_policy_node.demo import make_tiny_checkpoint

    make_tiny_checkpoint(ckpt)
    probe = _Probe()
    bridge = _start([PY, "-m", "sim_bridge", "--config", "config/sim.yaml", "--ros-args", "-p",
                     "publish_instruction:=false"], work / "bridge.log")
    out: dict = {"window_s": WINDOW_S}
    try:
        out.update(_run_case("idle", ckpt, "process", False, work, probe))
        out.update(_run_case("process_worker", ckpt, "process", True, work, probe))
        out.update(_run_case("thread_worker", ckpt, "thread", True, work, probe))
    finally:
        _stop(bridge)
        probe.close()
    base = out.get("idle.control_period_p99_ms", float("nan"))
    for case in ("process_worker", "thread_worker"):
        out[f"{case}.p99_vs_idle"] = out.get(f"{case}.control_period_p99_ms", np.nan) / base
    print("node bench (nominal control period 10 ms):")
    for k in ("control_period_p50_ms", "control_period_p99_ms", "control_period_max_ms",
              "received_period_p99_ms", "commands_lost", "end_to_end_p50_ms",
              "end_to_end_p99_ms", "inference_p50_ms", "chunks_received"):
        row = "  ".join(f"{c}={out.get(f'{c}.{k}', float('nan'))!s:>8.8}"
                        for c in ("idle", "process_worker", "thread_worker"))
        print(f"  {k:24s} {row}")
    print(f"  p99 period vs idle: process {out['process_worker.p99_vs_idle']:.2f}x, "
          f"thread {out['thread_worker.p99_vs_idle']:.2f}x")
    return {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in out.items()}


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))

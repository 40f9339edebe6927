"""Policy node benchmark: end-to-end latency, control-period jitter, commands lost.

Runs the sim bridge and the policy node (tiny random checkpoint) as real processes, several
ways, side by side: the node idle (no inference); running with the inference worker in its
own process (the default: control thread SCHED_FIFO); the same with the worker subscribing
to the cameras itself (cameras_in_worker), with the callback thread SCHED_FIFO below the tick
(executor_priority), and with both; the same with the live viewer
beside it (its CPU measured); the same with the whole joint plan solved before the worker
answers (plan_ahead_steps 0: IK on the latency path); the same at
normal priority
(control_priority 0); at normal priority with the worker niced instead (worker_nice 10); and
with the worker as a thread of the node (GIL shared with the control loop). The node's
latency window is sized to the measuring window, so its p99 is over every period of it (2000
at 20 s), not over the last 1000 only. The node runs on the wall clock here (use_sim_time false, time_base
receive), so its timer is its own and not paced by the bridge's /clock; "image stamp" is
then the image's receive time in the node. Figures are printed, never asserted.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from xr1_policy_node.harness import Child, SpinningNode, free_port

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
WINDOW_S = float(os.environ.get("XR1_NODE_BENCH_WINDOW_S", "20"))
# A comma-separated subset of CASES' names, run in that order (idle is always run first: the
# ratios need it).
ONLY = os.environ.get("XR1_NODE_BENCH_CASES", "")


class _Probe(SpinningNode):
    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from trajectory_msgs.msg import JointTrajectory
        from xr1_msgs.msg import PolicyStatus

        from xr1_msgs_py import qos, topics

        super().__init__("xr1_node_bench_probe")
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
        self.start()

    def _cmd(self, _m) -> None:
        with self.lock:
            self.cmd_times.append(time.monotonic())

    def _status(self, m) -> None:
        self.status, self.status_time = m, time.monotonic()

    def _diag(self, m) -> None:
        if m.status:
            self.diag = {kv.key: kv.value for kv in m.status[0].values}

def _wait(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.1)
    return False


CASES = (  # name, instruction sent, node params
    ("idle", False, ()),
    # The default: the node receives the images and copies them to the worker; its executor
    # thread (every callback) at normal priority.
    ("process_worker", True, ()),
    # The same without the plan topics (xr1/plan/*, xr1/executed/*; published by default by a
    # thread of their own): what plan publishing costs the control period.
    ("process_no_plans", True, ("publish_plans=false",)),
    # The default with the live viewer beside it (`viz --live`, serving, no browser attached):
    # what it costs the control period, and its own CPU over the window.
    ("process_viewer", True, ()),
    # The worker subscribes to the cameras itself: no image enters the control process.
    ("cameras_in_worker", True, ("cameras_in_worker=true",)),
    # The callback thread SCHED_FIFO below the control thread: the OS no longer preempts it
    # while it holds the GIL the tick waits for.
    ("executor_fifo", True, ("executor_priority=10",)),
    ("both", True, ("cameras_in_worker=true", "executor_priority=10")),
    ("process_whole_plan", True, ("plan_ahead_steps=0",)),  # IK of the whole chunk first
    ("process_normal_prio", True, ("control_priority=0",)),
    ("process_niced_worker", True, ("control_priority=0", "worker_nice=10")),
    ("thread_worker", True, ("worker=thread",)),
    # A split pair on this machine: an inference node publishing /xr1/action_chunk and the
    # executor (measured) solving IK and commanding; its "transport" stage is the DDS hop.
    ("split_executor", True, ("role=executor",)),
)
INFERENCE_NODE = ("--role", "inference", "--ros-args", "-r", "/xr1/status:=/xr1/inference/status",
                  "-r", "/diagnostics:=/inference/diagnostics", "-r", "__node:=xr1_inference")


def _cases() -> tuple:
    if not ONLY:
        return CASES
    wanted = {"idle", *ONLY.split(",")}
    unknown = wanted - {c[0] for c in CASES}
    if unknown:
        raise SystemExit(f"XR1_NODE_BENCH_CASES: unknown {sorted(unknown)}")
    # In the order given (idle first), so an ordering effect (a machine whose load changes
    # during the run) can be checked by running the same cases the other way round.
    by_name = {c[0]: c for c in CASES}
    return (by_name["idle"], *(by_name[n] for n in dict.fromkeys(ONLY.split(",")) if n != "idle"))


def _run_case(name: str, ckpt: str, sets: tuple[str, ...], instruct: bool, work: Path,
              probe: _Probe) -> dict:
    # At 100 Hz the node's last WINDOW_S * 100 periods are exactly our measuring window.
    window = int(100 * WINDOW_S)
    common = [PY, "-m", "xr1_policy_node", "--config", "config/node.yaml", "--checkpoint", ckpt,
              "--set", "use_sim_time=false", "--set", "time_base=receive",
              "--set", f"latency_window={window}"]
    node = Child(f"node_{name}", [*common, *[a for kv in sets for a in ("--set", kv)]], work)
    split = "role=executor" in sets
    helper = Child(f"inference_{name}", [*common, *INFERENCE_NODE], work) if split else None
    viewer = Child(f"viewer_{name}", [PY, "-m", "xr1_policy_node.viz", "--live", "--port",
                                      str(free_port()), "--grpc-port", str(free_port())],
                   work) if name == "process_viewer" else None
    viewer_cpu = np.nan
    try:
        probe.status = None
        if not _wait(lambda: probe.status is not None and probe.status.commands_published > 50,
                     120):
            return {f"{name}.error": "node did not come up"}
        if instruct:
            subprocess.run([PY, "-m", "xr1_msgs_py", "topic", "pub", "/instruction",
                            "std_msgs/msg/String", "{data: 'pick up the red cube'}", "--once", "-w", "1"],
                           cwd=ROOT, check=True, timeout=60)
            _wait(lambda: probe.status.chunks_received >= 2, 60)
        s0, t0 = probe.status, probe.status_time
        with probe.lock:
            probe.cmd_times.clear()
        cpu0 = _cpu_s(viewer.pid) if viewer is not None else np.nan
        time.sleep(WINDOW_S)
        if viewer is not None:  # a fraction of one core over the window
            viewer_cpu = (_cpu_s(viewer.pid) - cpu0) / WINDOW_S
        s1, t1 = probe.status, probe.status_time
        with probe.lock:
            times = np.array(probe.cmd_times)
        d = probe.diag
    finally:
        node.stop()
        for child in (helper, viewer):
            if child is not None:
                child.stop()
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

    stages = {f"{name}.stage.{k}_p50_ms": 1e3 * v
              for k, v in zip(s1.latency_stages, s1.latency_stages_p50, strict=True)}
    stages.update({f"{name}.stage.{k}_p99_ms": 1e3 * v
                   for k, v in zip(s1.latency_stages, s1.latency_stages_p99, strict=True)})
    return {
        **stages,
        f"{name}.control_period_p50_ms": 1e3 * f("control_period_p50"),
        f"{name}.control_period_p99_ms": 1e3 * f("control_period_p99"),
        f"{name}.control_period_max_ms": 1e3 * f("control_period_max"),
        **{f"{name}.control_{w}_{q}_ms": 1e3 * f(f"control_{w}_{q}")
           for w in ("wake_late", "tick_time") for q in ("p50", "p99", "max")},
        f"{name}.received_period_p99_ms": float(1e3 * np.percentile(period, 99)),
        f"{name}.commands_published": int(published),
        f"{name}.commands_received": int(received),
        f"{name}.commands_lost": int(max(0, published - received)),
        f"{name}.chunks_received": int(s1.chunks_received - s0.chunks_received),
        f"{name}.inference_p50_ms": 1e3 * s1.inference_latency_p50,
        f"{name}.end_to_end_p50_ms": 1e3 * s1.end_to_end_latency_p50,
        f"{name}.end_to_end_p99_ms": 1e3 * s1.end_to_end_latency_p99,
        f"{name}.control_thread": d.get("control_thread", "?"),
        f"{name}.mode": s1.mode_name,
        f"{name}.faults": ",".join(s1.faults),
        **({f"{name}.viewer_cpu_cores": float(viewer_cpu)} if viewer is not None else {}),
    }


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process and its waited-for children (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return sum(int(v) for v in fields[11:15]) / os.sysconf("SC_CLK_TCK")


def run() -> dict:
    work = Path(tempfile.mkdtemp(prefix="xr1_node_bench_"))
    ckpt = str(work / "tiny")
    from xr1_policy_node.sim_loop.demo import make_tiny_checkpoint

    make_tiny_checkpoint(ckpt)
    probe = _Probe()
    bridge = Child("bridge", [PY, "-m", "sim_bridge", "--config", "config/sim.yaml",
                              "--ros-args", "-p", "publish_instruction:=false"], work)
    out: dict = {"window_s": WINDOW_S}
    try:
        for name, instruct, sets in _cases():
            out.update(_run_case(name, ckpt, sets, instruct, work, probe))
    finally:
        bridge.stop()
        probe.close()
    base = out.get("idle.control_period_p99_ms", float("nan"))
    names = [c[0] for c in _cases()]
    for case in names[1:]:
        p99 = out.get(f"{case}.control_period_p99_ms", np.nan)
        out[f"{case}.p99_vs_idle"] = p99 / base
        out[f"{case}.p99_vs_nominal"] = p99 / 10.0
    print("node bench (nominal control period 10 ms):")
    for k in ("control_period_p50_ms", "control_period_p99_ms", "control_period_max_ms",
              "control_wake_late_p50_ms", "control_wake_late_p99_ms", "control_wake_late_max_ms",
              "control_tick_time_p50_ms", "control_tick_time_p99_ms", "control_tick_time_max_ms",
              "received_period_p99_ms", "commands_lost", "end_to_end_p50_ms",
              "end_to_end_p99_ms", "inference_p50_ms", "chunks_received"):
        row = "  ".join(f"{c}={out.get(f'{c}.{k}', float('nan'))!s:>8.8}" for c in names)
        print(f"  {k:24s} {row}")
    print("latency breakdown, ms p50 / p99 (camera stamp -> first command; runtime/stats.py):")
    from xr1_policy_node.runtime.stats import STAGES

    for stage in (*STAGES, "sum"):
        cells = []
        for c in names[1:]:
            if stage == "sum":
                p50 = sum(out.get(f"{c}.stage.{s}_p50_ms", np.nan) for s in STAGES)
                cells.append(f"{c}={p50:6.1f} vs e2e {out.get(f'{c}.end_to_end_p50_ms', np.nan):6.1f}")
            else:
                cells.append(f"{c}={out.get(f'{c}.stage.{stage}_p50_ms', np.nan):6.1f} / "
                             f"{out.get(f'{c}.stage.{stage}_p99_ms', np.nan):6.1f}")
        print(f"  {stage:12s} " + "  ".join(cells))
    hop = (out.get("split_executor.stage.transport_p50_ms", np.nan),
           out.get("split_executor.stage.transport_p99_ms", np.nan))
    out["dds_hop_p50_ms"], out["dds_hop_p99_ms"] = hop
    print(f"  DDS hop of a split pair (inference node -> executor, this machine): p50 "
          f"{hop[0]:.1f} ms, p99 {hop[1]:.1f} ms; end to end p50 split "
          f"{out.get('split_executor.end_to_end_p50_ms', np.nan):.1f} ms (from the observation) "
          f"vs combined {out.get('process_worker.end_to_end_p50_ms', np.nan):.1f} ms")
    if "process_viewer" in names:
        print(f"  the live viewer beside the node: "
              f"{out.get('process_viewer.viewer_cpu_cores', np.nan):.2f} of a core")
    for case in names[1:]:
        print(f"  {case}: p99 period {out[f'{case}.p99_vs_nominal']:.2f}x nominal, "
              f"{out[f'{case}.p99_vs_idle']:.2f}x idle "
              f"({out.get(f'{case}.control_thread', '?')})")
    return {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in out.items()}


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))

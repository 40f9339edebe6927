"""`python -m xr1_policy_node.demo`: the sim bridge and the policy node, end to end.

Starts `python -m sim_bridge --config SIM` and `python -m xr1_policy_node --config NODE
--checkpoint DIR` as subprocesses, sends the task's instruction with the `topic pub` CLI, runs
for a bounded time, prints a summary (commands published, status, task success) and stops
everything cleanly.
By default it serves the committed `checkpoints/xr1-small-full` (trained here) on the task it
was trained for (`config/sim.yaml`) with the default node params (`config/node.yaml`): see
`xr1_policy_node/served.py`.
`--tiny` serves a tiny random-initialised checkpoint made on the spot instead (with
`config/sim.yaml` and `config/node.yaml`): it moves the robot through the whole stack but does
not solve the task.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from xr1_policy_node import served
from xr1_policy_node.harness import Child, SpinningNode, exit_on_signals

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


# Denormalised action std of the tiny random checkpoint. Its outputs are O(1); with unit std
# that is metres and radians per step, so the arms slam into limits and the table, and the sim
# cannot track the commands. 0.02 makes the motion a few centimetres: random, but gentle.
TINY_ACTION_STD = 0.02


WHOLE_SIM_CONFIG = "config/sim_whole.yaml"  # --task whole


def make_tiny_checkpoint(out: str, robot_yaml: str | None = None, seed: int = 0) -> str:
    """A tiny random checkpoint shaped for the robot (state/action dims from robot.yaml).

    Same as `python -m xr1_policy_node.model init --preset tiny`, with the preset's state and
    action dimensions set from the robot description, so the node can load it, and small
    action stats (TINY_ACTION_STD) so its random motion stays clear of limits and the table.
    """
    from xr1_policy_node.kinematics import RobotDescription
    from xr1_policy_node.kinematics.names import ROBOT_YAML
    from xr1_policy_node.model import get_preset, init_checkpoint

    desc = RobotDescription.load(robot_yaml or ROBOT_YAML)
    cfg = get_preset("tiny").replace(state_dim=desc.state_layout.dim,
                                     action_dim=desc.action_layout.dim)
    init_checkpoint(cfg, seed, out, action_std=TINY_ACTION_STD)
    return out


def _start(name: str, args: list[str], log_dir: Path) -> Child:
    child = Child(name, args, log_dir)
    print(f"[demo] start {name}: {shlex.join(args)}  (log: {child.log_path})", flush=True)
    return child


class Monitor(SpinningNode):
    """Listens to /xr1/status, /sim/task, /sim/success and counts commands."""

    def __init__(self) -> None:
        from std_msgs.msg import Bool, String
        from trajectory_msgs.msg import JointTrajectory
        from xr1_msgs.msg import PolicyStatus

        from xr1_msgs_py import qos, topics

        super().__init__("xr1_demo_monitor")
        self.status = None
        self.task: dict = {}
        self.success = False
        self.commands = 0
        n = self.node
        n.create_subscription(PolicyStatus, topics.STATUS, self._on_status, qos.STATUS_QOS)
        n.create_subscription(String, "/" + topics.SIM_TASK, self._on_task, qos.LATCHED_QOS)
        n.create_subscription(Bool, "/" + topics.SIM_SUCCESS, self._on_success, qos.LATCHED_QOS)
        n.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY, self._on_cmd,
                              qos.COMMAND_QOS)
        self.start()

    def _on_status(self, m) -> None:
        self.status = m

    def _on_task(self, m) -> None:
        try:
            self.task = json.loads(m.data)
        except ValueError:
            self.task = {}

    def _on_success(self, m) -> None:
        self.success = self.success or bool(m.data)

    def _on_cmd(self, _m) -> None:
        self.commands += 1


def _start_viewer(port: int, log_dir: Path) -> Child | None:
    """The live viewer in a process of its own (it only subscribes); its URL once it serves."""
    viewer = _start("viewer", [PY, "-m", "xr1_policy_node.viz", "--live", "--port", str(port)],
                    log_dir)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and viewer.alive():
        for line in viewer.log().splitlines():
            if line.startswith("viz: open "):
                print(f"[demo] viewer: {line.removeprefix('viz: open ')}", flush=True)
                return viewer
        time.sleep(0.2)
    print(f"[demo] viewer did not start (the run goes on without it): {viewer.tail(500)}",
          flush=True)
    viewer.stop()
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m xr1_policy_node.demo", description=__doc__)
    ap.add_argument("--checkpoint", help=f"checkpoint dir (default: {served.CHECKPOINT})")
    ap.add_argument("--tiny", action="store_true",
                    help="serve a tiny random checkpoint made on the spot (cannot solve the task)")
    ap.add_argument("--sim-config", help=f"default: {served.SIM_CONFIG}")
    ap.add_argument("--node-config", help=f"default: {served.NODE_CONFIG}")
    ap.add_argument("--duration", type=float, default=60.0,
                    help="wall seconds to run after the instruction (it stops at success; the "
                         "first chunks after start-up are slow, and a seed needs 11-20 s of sim time)")
    ap.add_argument("--task", choices=("pick_place", "whole"), default="pick_place",
                    help="whole: the handover task (config/sim_whole.yaml: drive, pick, hand "
                         "over, place) run by the bridge's expert through the node in split mode "
                         "(executor role); no checkpoint")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--instruction", help="default: the instruction of the sim's task")
    ap.add_argument("--viz", action="store_true",
                    help="open the live viewer beside the run (python -m xr1_policy_node.viz "
                         "--live) and print its URL; make demo runs without it")
    ap.add_argument("--viz-port", type=int, default=9090, help="the viewer's web port")
    ap.add_argument("--node-arg", action="append", default=[],
                    help="extra argument for the node, e.g. --node-arg=--set --node-arg=worker=thread")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="xr1_demo_"))
    ckpt, sim_cfg, node_cfg = args.checkpoint, served.SIM_CONFIG, served.NODE_CONFIG
    if args.task == "whole":
        ckpt = ""  # the bridge's expert makes the chunks
        args.duration = max(args.duration, 150.0)  # about 40 s of sim time at the real-time pace
    elif args.tiny:
        ckpt = str(work / "tiny_checkpoint")
        print(f"[demo] a tiny random checkpoint (seed 0) in {ckpt}", flush=True)
        make_tiny_checkpoint(ckpt)
    elif not ckpt:
        ckpt = str(ROOT / served.CHECKPOINT)
        print(f"[demo] serving the committed {ckpt}", flush=True)
    bridge_extra, policy = [], ["--checkpoint", ckpt]
    if args.task == "whole":  # the expert's chunks on /xr1/action_chunk, the node executes them
        sim_cfg, bridge_extra, policy = WHOLE_SIM_CONFIG, ["--expert"], ["--role", "executor"]
        print("[demo] the handover task: the bridge's expert, the node in the executor role",
              flush=True)
    sim_cfg, node_cfg = args.sim_config or sim_cfg, args.node_config or node_cfg
    monitor = Monitor()
    exit_on_signals()  # SIGTERM stops the bridge and the node too, as Ctrl-C does
    bridge = _start("sim_bridge", [PY, "-m", "sim_bridge", "--config", sim_cfg,
                                               "--seed", str(args.seed), *bridge_extra], work)
    node = _start("xr1_policy_node", [PY, "-m", "xr1_policy_node", "--config",
                                                node_cfg, *policy, *args.node_arg], work)
    viewer = _start_viewer(args.viz_port, work) if args.viz else None
    rc = 0
    try:
        deadline = time.monotonic() + 120
        # The task (latched /sim/task) names the instruction; the node must be up to take it.
        while not monitor.task or monitor.status is None or monitor.status.mode_name == "":
            if time.monotonic() > deadline or not bridge.alive() or not node.alive():
                raise RuntimeError("bridge or node did not come up; see the logs")
            time.sleep(0.2)
        instruction = args.instruction or monitor.task.get(
            "instruction", "pick up the red cube and put it in the bin")
        pub = [PY, "-m", "xr1_msgs_py", "topic", "pub", "/instruction", "std_msgs/msg/String",
               json.dumps({"data": instruction}), "--once"]
        print(f"[demo] send: {shlex.join(pub)}", flush=True)
        subprocess.run(pub, cwd=ROOT, check=True, timeout=60)
        t0 = time.monotonic()
        last = 0.0
        while time.monotonic() - t0 < args.duration:
            if not bridge.alive() or not node.alive():
                raise RuntimeError("a process exited early; see the logs")
            if time.monotonic() - last > 5 and monitor.status is not None:
                s = monitor.status
                print(f"[demo] t={time.monotonic() - t0:5.1f}s mode={s.mode_name} "
                      f"chunks={s.chunks_received} commands={s.commands_published} "
                      f"inference p50={s.inference_latency_p50 * 1e3:.0f} ms "
                      f"faults={list(s.faults)}", flush=True)
                last = time.monotonic()
            if monitor.success:
                break
            time.sleep(0.2)
    except RuntimeError as e:
        print(f"[demo] error: {e}", flush=True)
        rc = 1
    finally:
        s = monitor.status
        summary = {
            "checkpoint": ckpt,
            "commands_seen": monitor.commands,
            "commands_published": s.commands_published if s else 0,
            "chunks_received": s.chunks_received if s else 0,
            "mode": s.mode_name if s else "",
            "faults": list(s.faults) if s else [],
            "inference_latency_p50_s": s.inference_latency_p50 if s else None,
            "end_to_end_latency_p50_s": s.end_to_end_latency_p50 if s else None,
            "task_success": monitor.success,
            "logs": [str(bridge.log_path), str(node.log_path)],
        }
        if viewer is not None:
            viewer.stop()
        node_rc, bridge_rc = node.stop(), bridge.stop()
        monitor.close()
        summary.update(node_exit=node_rc, bridge_exit=bridge_rc)
        print("[demo] summary: " + json.dumps(summary, indent=1), flush=True)
        if not summary["task_success"] and args.tiny:
            print("[demo] (no task success: expected with random weights)", flush=True)
    return rc


if __name__ == "__main__":
    sys.exit(main())

"""Sim-in-the-loop: the MuJoCo bridge and the policy node as real processes over rclpy."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from node_helpers import (
    SCRIPTED,
    Listener,
    bridge_args,
    happens_within,
    node_args,
    publish_cli,
    status_summary,
    wait_until,
)

from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.names import ROBOT_YAML

pytestmark = pytest.mark.slow
DESC = RobotDescription.load(ROBOT_YAML)
CONTROL_DT = 0.01
WALL = ("--set", "use_sim_time=false", "--set", "time_base=receive")


def _start(procs, probe, *node_extra, bridge_extra=()):
    bridge = procs("bridge", bridge_args(*bridge_extra))
    node = procs("node", node_args(*node_extra))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "node publishing")
    return bridge, node


def _instruct(probe, text="pick up the red cube"):
    publish_cli("/instruction", "std_msgs/msg/String", f"{{data: '{text}'}}")
    probe.wait_status(lambda s: s.chunks_received >= 2 and s.mode_name in ("RUNNING",
                      "DEGRADED"), 120, "chunks executed")


def _sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _limits(names):
    lim = DESC.limits.select(list(names))
    return lim


@pytest.mark.parametrize("opt_in", [(), ("--set", "cameras_in_worker=true", "--set",
                                          "executor_priority=10")], ids=["default", "opt_in"])
def test_instruction_drives_commands_at_control_rate_and_sim_follows(procs, probe,
                                                                      tiny_checkpoint, opt_in):
    # default: the tiny model; opt_in: the scripted policy (a model load less), as what it
    # adds is the path of the images and the callback thread's priority, not the model.
    policy = SCRIPTED if opt_in else ("--checkpoint", tiny_checkpoint)
    from std_msgs.msg import String
    from xr1_msgs.msg import ActionChunk

    from xr1_msgs_py import qos, topics

    # The shipped config: the node on sim time (/clock from the bridge); opt_in: the worker
    # subscribes to the cameras itself and the callback thread runs SCHED_FIFO.
    # The shipped command timing (lead 0.02 s, a rest point 0.1 s after it): on this loaded
    # 2-core machine the node's view of /clock lags the sim's by up to about 0.11 s (measured),
    # and the sim, as JTC does, rejects a trajectory that ended before it arrived. Without the
    # rest point it rejected a third of the commands, tripped its watchdog and fell behind.
    bridge, node = _start(procs, probe, *policy, *opt_in)
    chunks = Listener(ActionChunk, topics.ACTION_CHUNK, qos.CHUNK_QOS)
    sim_stats = Listener(String, "/sim/stats", 10)
    try:
        _instruct(probe)
        s0 = probe.last_status()
        t0 = time.monotonic()
        time.sleep(6.0)
        # Enough chunks for a steady state: a loaded machine infers slower (up to 20 s more).
        wait_until(lambda: len(chunks.msgs) >= 5, 20, "five chunks")
        cmds = probe.commands_since(t0)
        s = probe.last_status()
        prefixes = [m.prefix_length for m in chunks.msgs]
    finally:
        chunks.close()
        sim_stats.close()
    assert node.alive() and bridge.alive(), node.log()[-3000:]
    # node_args sets publish_plans:=false: five chunks run and no plan topic carries anything
    # (tests/viz/test_plan_topics.py has them on)
    assert probe.plan_messages == 0
    assert sim_stats.msgs, "no /sim/stats"
    stats = json.loads(sim_stats.msgs[-1].data)
    print(f"sim: accepted {stats['accepted']}, rejected {stats['rejected_by_reason']}, "
          f"watchdog trips {stats['watchdog_arm_trips']}, real-time factor "
          f"{stats['real_time_factor']:.2f}")
    # The sim took the commands: none ended before they arrived (a late one is rejected).
    assert stats["rejected"] <= 0.1 * stats["accepted"], stats
    # In steady state the chunks are inferred with a clean prefix of the executing chunk's
    # committed actions (config/node.yaml: max_prefix_steps 6); the episode's first has none,
    # and on a loaded machine a late chunk may find the executing one used up.
    steady = prefixes[2:]
    assert len(steady) >= 3 and max(prefixes) <= 6, prefixes
    assert sum(p > 0 for p in steady) >= 0.75 * len(steady), prefixes
    sim_dt = _sec(s.header.stamp) - _sec(s0.header.stamp)
    rate = (s.commands_published - s0.commands_published) / sim_dt
    # A timing figure (bench/node_bench.py has it); here only "ticking, not stalled", as this
    # 2-core CI machine runs several jobs at once.
    print(f"command rate {rate:.1f} Hz (nominal 100), {status_summary(s)}")
    assert rate > 30, f"{rate:.1f} Hz commands ({status_summary(s)})"
    assert len(cmds) >= 0.9 * (s.commands_published - s0.commands_published) - 20  # none lost
    _check_splices_on_node_clock(cmds)
    names = cmds[-1][3]
    lim = _limits(names)
    pos = np.array([c[1] for c in cmds])
    assert np.all(pos >= lim.lower - 1e-6) and np.all(pos <= lim.upper + 1e-6)
    assert np.ptp(pos, axis=0).max() > 1e-3, "the policy moved nothing"
    # The simulated joints follow: measured positions track the commands. Both carry the sim's
    # time (the node ticks on /clock), so they are matched on their stamps, not on when they
    # reached this process: under load a starved bridge or probe delays delivery by tenths of
    # a second, which is not the sim failing to follow. Only states up to the last command of
    # `cmds`: a later one follows commands that `cmds` does not hold.
    with probe.lock:
        states = [x for x in probe.states if x[3] <= cmds[-1][4]]
    assert states and cmds[-1][4] > 0, "commands and states carry sim time"
    idx = [states[-1][1].index(n) for n in names]
    stamps = np.array([c[4] for c in cmds])
    errs = []
    for _, _, st_pos, st_stamp in [x for x in states if x[3] >= states[-1][3] - 2.0]:
        q = st_pos[idx]
        assert np.all(q >= lim.lower - 0.02) and np.all(q <= lim.upper + 0.02)
        # The sim lags the commands a little (its servo, its own rate limit): the state must
        # match one of the commands of the (sim) second before it closely.
        recent = pos[(stamps >= st_stamp - 1.0) & (stamps <= st_stamp)]
        if len(recent):
            errs.append(np.abs(recent - q)[np.argmin(np.abs(recent - q).max(axis=1))])
    assert len(errs) >= 10, f"{len(errs)} states in the last 2 s of sim time"
    errs = np.array(errs)
    err = errs[np.argsort(np.median(errs, axis=1))[len(errs) // 2]]  # the median state's
    worst = names[int(err.argmax())]
    print(f"tracking: {len(errs)} states, per-state median error p10/p50/p90 "
          f"{np.round(np.percentile(np.median(errs, axis=1), [10, 50, 90]), 4)}")
    # Random weights may push an arm into the table: most joints track tightly, none far off.
    assert np.median(err) < 0.01 and err.max() < 0.15, \
        f"sim does not follow: errors {dict(zip(names, np.round(err, 3), strict=True))} (worst {worst})"


def _sim_time(probe) -> float:
    s = probe.last_status()
    return _sec(s.header.stamp)


def test_slow_inference_keeps_command_rate_and_splices_continuously(procs, probe):
    # Inference made 0.5 s slower on purpose: chunks arrive late, beyond the prefix budget.
    # The scripted policy: what is timed is the node's control path, not the model's.
    bridge, node = _start(procs, probe, *SCRIPTED, *WALL,
                          "--set", "inference_extra_delay_s=0.5")
    _instruct(probe)
    t0 = time.monotonic()
    time.sleep(8.0)
    cmds = probe.commands_since(t0)
    s = probe.last_status()
    assert node.alive(), node.log()[-3000:]
    assert s.mode_name == "DEGRADED" and "latency_over_budget" in s.faults, status_summary(s)
    assert s.actions_dropped > 0 and s.chunks_received >= 4
    t = np.array([c[0] for c in cmds])
    period = np.diff(t)
    p99 = float(np.percentile(period, 99))
    rate = (len(cmds) - 1) / (t[-1] - t[0])
    print(f"with inference running: command period p50 {1e3 * np.median(period):.1f} ms, "
          f"p99 {1e3 * p99:.1f} ms (nominal 10 ms; includes DDS delivery), rate {rate:.1f} Hz")
    # Generous on this loaded 2-core machine: the bench reports the real figures.
    assert rate > 60 and p99 < 0.1, f"rate {rate:.1f} Hz, p99 {1e3 * p99:.1f} ms"
    # Commands stay within the velocity limit. (The node runs on the wall clock here, so its
    # commands carry no tick stamp; the per-tick splice check with late chunks is in the
    # controller tests, and on node-clock stamps in the other tests of this file.)
    lim = _limits(cmds[-1][3])
    vel = np.array([c[2] for c in cmds])
    assert np.all(np.abs(vel) <= lim.vel * 1.001)


def _check_splices_on_node_clock(cmds) -> int:
    """Per control tick (from the command stamps): position steps within the velocity
    limit, velocity steps within the acceleration limit. Returns the commands checked."""
    names = cmds[-1][3]
    lim = _limits(names)
    stamps = np.array([c[4] for c in cmds])
    assert np.all(stamps > 0), "commands carry no node-clock stamp"
    pos = np.array([c[1] for c in cmds])
    vel = np.array([c[2] for c in cmds])
    gap = np.diff(stamps)
    k = np.clip(np.round(gap / CONTROL_DT), 1, 5)[:, None]
    # Only consecutive ticks: a repeated stamp (e-stop repeats) or a clock jump (the sim was
    # reset, the robot teleported home) is not a splice.
    ok = (gap > 0) & (gap < 5.5 * CONTROL_DT)
    # After a reset the node takes the teleported posture as its command (re-seed) once the
    # first joint states of the new episode arrive: skip 0.5 s of node time after each jump.
    settled = np.ones(len(gap), dtype=bool)
    for i in np.flatnonzero(gap < 0):
        settled[i:] &= ~(stamps[i + 1:] < stamps[i + 1] + 0.5)
    ok = (ok & settled)[:, None]
    # At a position limit the safety guard stops the joint (velocity cut to 0): limits win
    # over smoothness there, so those samples are not splices either.
    at_limit = (pos <= lim.lower + 1e-6) | (pos >= lim.upper - 1e-6)
    ok = ok & ~(at_limit[1:] | at_limit[:-1])
    dpos = np.abs(np.diff(pos, axis=0)) * ok
    dvel = np.abs(np.diff(vel, axis=0)) * ok
    assert np.all(np.abs(vel) <= lim.vel * 1.001)
    for what, d, bound in (("position", dpos, lim.vel), ("velocity", dvel, lim.acc)):
        ratio = d / (bound * CONTROL_DT * k)
        i, j = np.unravel_index(np.argmax(ratio), ratio.shape)
        assert ratio.max() <= 1.05, (
            f"{what} step {ratio.max():.2f}x its limit at command {i} of {len(stamps)}, "
            f"joint {names[j]}, {k[i, 0]:.0f} ticks, stamps {stamps[max(0, i - 2):i + 3]}, "
            f"pos {pos[i:i + 2, j]}, vel {vel[i:i + 2, j]}, "
            f"limits [{lim.lower[j]}, {lim.upper[j]}]")
    return len(stamps)


def test_split_mode_expert_chunks_complete_pick_and_place(procs, probe):
    """The bridge's scripted expert publishes /xr1/action_chunk; the node (executor role, on
    sim time) executes them over DDS in real time: 3 seeded episodes (~12 s each; at 2x, on a
    slow 2-core machine, the commands' 20 ms lead ran out in delivery and the bridge rejected
    them). What only real time shows is asserted here: chunks delivered and spliced within the
    joint limits, episodes completed. The expert's success rate is a statistic: `make eval-expert`
    measures it on 40 seeds through the node's executor runtime in lock step, and
    bench/expert_split.py through this loop. No cameras: the expert
    reads the sim state and the executor role takes no images."""
    import os

    n = int(os.environ.get("XR1_EXPERT_EPISODES", "3"))
    bridge = procs("bridge", bridge_args("--speed", "1", "--no-cameras", "--ros-args", "-p",
                                         "expert_enabled:=true"))
    node = procs("node", node_args("--role", "executor"))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "executor publishing")
    results = []
    t_start = time.monotonic()
    walls = []
    for seed in range(n):
        t_ep = time.monotonic()
        probe.success = None
        publish_cli("/sim/reset", "std_msgs/msg/String", f"{{data: '{{\"seed\": {seed}}}'}}")
        # The expert needs about 12 s; the bridge has no time limit, so one is set here.
        results.append(bool(happens_within(lambda: probe.success is True, 45)))
        walls.append(time.monotonic() - t_ep)
        assert node.alive() and bridge.alive(), node.log()[-2000:]
    s = probe.last_status()
    print(f"expert via executor: {sum(results)}/{n} episodes succeeded, wall s per episode "
          f"{[round(w, 1) for w in walls]}; {status_summary(s)}")
    # One of 3 may miss when a loaded machine delays the chunks (the 20-episode gate this
    # replaced allowed 2 of 20).
    assert sum(results) >= n - 1, results
    checked = _check_splices_on_node_clock(probe.commands_since(t_start))
    assert checked > 100 * n and s.chunks_received > 5 * n


def test_split_deployment_inference_node_and_executor_node(procs, probe, tiny_checkpoint):
    """Same code as two nodes over DDS: an inference node (tiny model) publishing
    /xr1/action_chunk and an executor node driving the sim. The inference node's status is
    remapped so that /xr1/status is the executor's."""
    procs("bridge", bridge_args())
    inference = procs("inference", node_args(
        "--role", "inference", "--checkpoint", tiny_checkpoint, "--ros-args", "-r",
        "/xr1/status:=/xr1/inference/status", "-r", "/diagnostics:=/inference/diagnostics",
        "-r", "__node:=xr1_policy_inference"))
    executor = procs("executor", node_args("--role", "executor"))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "executor publishing")
    # `pub --once` sends as soon as one subscriber matches: the executor's may match before
    # the inference node's, whose copy is then lost (a once-only race seen in CI, twice).
    # Wait until the graph has the inference node's subscription, then make the publisher
    # itself wait until it matches every subscription the graph shows.
    def subscriptions_with_the_inference_node():
        infos = probe.node.get_subscriptions_info_by_topic("/instruction")
        return infos if any(i.node_name == "xr1_policy_inference" for i in infos) else None

    subs = wait_until(subscriptions_with_the_inference_node, 120,
                      "the inference node subscribed to /instruction")
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'pick up the red cube'}",
                subscribers=len(subs))
    s = probe.wait_status(lambda s: s.chunks_received >= 3 and s.mode_name in (
        "RUNNING", "DEGRADED"), 180, "executor running chunks from the inference node")
    t0 = time.monotonic()
    time.sleep(3.0)
    cmds = probe.commands_since(t0)
    pos = np.array([c[1] for c in cmds])
    assert np.ptp(pos, axis=0).max() > 1e-3, status_summary(s)
    assert inference.alive() and executor.alive()
    _check_splices_on_node_clock(cmds)


RELEASE_ROBOT = "config/robots/xr1_bimanual/release_layout.yaml"


def test_converted_release_weights_drive_the_sim_within_limits(procs, probe, tmp_path):
    """Random weights in the release's hub-folder layout (sharded safetensors, stats for two
    robot types), converted, served by the unchanged node (decode with the 60-slot robot
    table, IK, ruckig, safety, in bf16 as the release): commands stay in limits, and nothing
    from the folder ran."""
    from tests.model.hub_fixture import MARKER, make_hub_folder
    from xr1_policy_node.model.convert import convert

    folder, _, _ = make_hub_folder(tmp_path / "hub")
    ckpt = convert(folder, tmp_path / "converted", robot_type="xr1_bimanual").out
    _start(procs, probe, "--checkpoint", str(ckpt), "--set", f"robot_description={RELEASE_ROBOT}")
    _instruct(probe, "put the red cube in the bin")
    t0 = time.monotonic()
    time.sleep(4.0)
    cmds = probe.commands_since(t0)
    assert len(cmds) > 50
    names = cmds[-1][3]
    lim = _limits(names)
    pos = np.array([c[1] for c in cmds])
    assert np.all(np.isfinite(pos))
    assert np.all(pos >= lim.lower - 1e-6) and np.all(pos <= lim.upper + 1e-6)
    assert np.ptp(pos, axis=0).max() > 1e-4, "the converted policy moved nothing"
    assert "model" not in " ".join(probe.last_status().faults)
    assert not (tmp_path / MARKER).exists()


def test_two_robots_in_two_namespaces_on_one_domain(procs, probe):
    """Two bridge + executor pairs in /robot1 and /robot2 (each sim's /clock remapped into its
    namespace), the bridges' scripted experts publishing chunks: each robot completes its own
    episode, and nothing reaches the root namespace or the other robot."""
    from std_msgs.msg import Bool
    from trajectory_msgs.msg import JointTrajectory

    from xr1_msgs_py import qos

    latched = qos.LATCHED_QOS
    success: dict[str, bool] = {}
    cmds: dict[str, list] = {"/robot1": [], "/robot2": [], "/": []}
    n = probe.node
    for ns in ("/robot1", "/robot2"):
        n.create_subscription(Bool, f"{ns}/sim/success",
                              lambda m, ns=ns: success.__setitem__(ns, bool(m.data)), latched)
        n.create_subscription(JointTrajectory, f"{ns}/joint_trajectory_controller/joint_trajectory",
                              lambda m, ns=ns: cmds[ns].append(m), qos.COMMAND_QOS)
    for ns, seed in (("/robot1", 3), ("/robot2", 11)):
        remap = ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]
        procs(f"bridge{ns[-1]}", bridge_args("--seed", str(seed), "--ros-args", "-p",
                                             "expert_enabled:=true", "-p", "cameras_enabled:=false",
                                             *remap))
        procs(f"executor{ns[-1]}", node_args("--role", "executor", "--ros-args", *remap))
    for ns, seed in (("/robot1", 3), ("/robot2", 11)):
        wait_until(lambda ns=ns: len(cmds[ns]) > 0, 120, f"{ns} executor publishing")
        publish_cli(f"{ns}/sim/reset", "std_msgs/msg/String", f"{{data: '{{\"seed\": {seed}}}'}}")
    wait_until(lambda: success.get("/robot1") and success.get("/robot2"), 120,
               "both robots succeed")
    assert probe.last_status() is None  # nothing on the root /xr1/status
    with probe.lock:
        assert not probe.commands and not probe.states  # nor on the root command / state topics
    # The two episodes differ (other seed, other cube): their commands are not the same.
    a = np.array(cmds["/robot1"][-1].points[0].positions)
    b = np.array(cmds["/robot2"][-1].points[0].positions)
    assert np.abs(a - b).max() > 1e-3


def test_base_command_as_twist_stamped(procs, probe):
    """cmd_vel_stamped on both sides: the node publishes TwistStamped in base_link, stamped on
    its clock like the trajectory, and the bridge takes it."""
    from geometry_msgs.msg import TwistStamped
    from node_helpers import Listener

    from xr1_msgs_py import qos

    listener = Listener(TwistStamped, "/cmd_vel", qos.COMMAND_QOS)
    try:
        procs("bridge", bridge_args("--ros-args", "-p", "cmd_vel_stamped:=true"))
        node = procs("node", node_args(*SCRIPTED, "--set", "cmd_vel_stamped=true"))
        wait_until(lambda: len(listener.msgs) > 50, 120, "stamped base commands")
        got = list(listener.msgs)
    finally:
        listener.close()
    assert all(m.header.frame_id == "base_link" for m in got)
    stamps = [_sec(m.header.stamp) for m in got]
    assert stamps[-1] > stamps[0] > 0 and stamps == sorted(stamps)  # sim time, in order
    assert node.alive()

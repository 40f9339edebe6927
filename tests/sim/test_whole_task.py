"""The handover task (config/sim_whole.yaml): drive to the table, pick with the arm on the cube's
side, hand the cube to the other gripper, place it in the bin on the other side; the base's
keep-out; the expert through the node's executor runtime (no ROS: lock step)."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from sim_bridge.config import load_config
from sim_bridge.expert_handover import DOCK, base_twist
from sim_bridge.sim import SimCore
from sim_bridge.task_handover import HandoverSpec, sample_handover

WHOLE = "config/sim_whole.yaml"


@pytest.fixture(scope="module")
def cfg():
    return load_config(WHOLE).replace(cameras_enabled=False)


@pytest.fixture
def sim(cfg) -> SimCore:
    return SimCore(cfg)


def test_episodes_start_away_from_the_table_with_the_bin_across(cfg):
    """Every draw: the base 0.5-0.9 m back at a heading within +/-0.4 rad, both cubes on the
    target's side, the bin on the other side; deterministic in (seed, episode)."""
    sides = set()
    for seed in range(60):
        spec = sample_handover(cfg, 0, seed)
        assert isinstance(spec, HandoverSpec) and spec.task == "handover"
        x, y, yaw = spec.base_start
        assert -0.9 <= x <= -0.5 and abs(y) <= 0.1 and abs(yaw) <= 0.4
        sign = 1.0 if spec.side == "left" else -1.0
        assert all(sign * p.y >= cfg.cube_y_min for p in spec.cubes.values())
        assert sign * spec.bin_xy[1] <= -(abs(cfg.bin_y) - cfg.bin_jitter)
        assert spec.target in spec.instruction
        sides.add(spec.side)
    assert sides == {"left", "right"}
    assert sample_handover(cfg, 3, 7) == sample_handover(cfg, 3, 7)
    assert sample_handover(cfg, 3, 7, target="red").cubes == sample_handover(cfg, 3, 7).cubes


def test_reset_puts_the_base_where_the_episode_says(sim):
    spec = sim.reset(seed=4)
    q = sim.joint_positions()[sim.index.base_cols]
    assert np.allclose(q, spec.base_start)
    # the arms at home cannot reach either cube from there
    ee = sim.task.ee_positions(sim.data)
    cube = sim.task.cube_pose(sim.data, spec.target)[0]
    assert np.min(np.linalg.norm(ee - cube, axis=1)) > 0.35
    assert not sim.task.milestones.arrived


def test_an_absent_colour_is_refused_and_the_scene_stays(sim):
    spec = sim.reset(seed=2)
    with pytest.raises(ValueError, match="blue"):
        sim.reset(seed=2, target="blue")
    assert sim.spec == spec


def test_the_bin_is_beyond_the_picking_arms_reach():
    """With the base at the table and the waist straight, the arm on the cube's side cannot put
    its EE top-down over the part of the bin nearest to it (the cube inside), at any release
    height; the other arm reaches the bin's centre. So the cube must change hands."""
    from xr1_policy_node.kinematics.description import RobotDescription
    from xr1_policy_node.kinematics.ik import ArmIK
    from xr1_policy_node.kinematics.robot_model import RobotModel

    cfg = load_config(WHOLE)
    desc = RobotDescription.load(cfg.resolve(cfg.robot_yaml))
    model = RobotModel(desc)
    home = np.array(desc.home, dtype=float)
    ik = {a: ArmIK(desc, a, model) for a in ("left", "right")}
    inner = 0.07 - 0.0225  # bin interior half width less the cube's half

    def error(arm: str, pos) -> float:
        q = home.copy()
        T = np.eye(4)
        T[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]  # top-down
        T[:3, 3] = pos
        for _ in range(5):  # restarts from the last answer: IK's best, not its first try
            r = ik[arm].solve(T, q, q[ik[arm].cols], posture=home[ik[arm].cols])
            q[ik[arm].cols] = r.q
        return r.pos_err

    for side, sign in (("left", 1.0), ("right", -1.0)):
        other = "right" if side == "left" else "left"
        for dx in (-cfg.bin_jitter, cfg.bin_jitter):
            bx = cfg.bin_x + dx
            by = -sign * (abs(cfg.bin_y) - cfg.bin_jitter)  # the bin nearest the picking arm
            floor = 0.73
            assert error(other, (bx, by, floor + 0.03)) < 1e-3
            for z in (0.03, 0.08, 0.13):
                near = (bx - inner, by + sign * inner, floor + z)
                assert error(side, near) > 0.03, (side, near)


def test_keep_out_stops_a_twist_into_the_table_and_lets_it_back_off(sim, cfg):
    sim.reset(seed=0)
    ko = sim.keep_out
    assert ko is not None and ko.keep_out == cfg.base_keep_out
    clearances = []
    for _ in range(500):  # 0.4 m/s at the table for 5 s: 2 m, the table is < 1 m away
        sim.submit_twist(0.4, 0.05, 0.2)
        sim.step_control()
        clearances.append(ko.clearance)
    assert ko.stopped and ko.stops == 1
    assert min(clearances) >= cfg.base_keep_out - 0.005
    assert min(clearances) <= cfg.base_keep_out + 0.4 * ko.lookahead + 0.01  # at the line
    stats = sim.stats()
    assert stats["keep_out_stops"] == 1 and stats["keep_out_stopped"] is True
    assert np.abs(sim.data.qvel[sim.index.dof_adr[sim.index.base_cols]]).max() < 1e-3
    x0 = sim.joint_positions()[sim.index.base_cols[0]]
    for _ in range(50):  # backing off passes
        sim.submit_twist(-0.2, 0.0, 0.0)
        sim.step_control()
    assert not ko.stopped and sim.joint_positions()[sim.index.base_cols[0]] < x0 - 0.05


def test_arrived_once_the_base_is_at_the_table(sim):
    spec = sim.reset(seed=1)
    assert abs(spec.base_start[2]) > 0.05
    for _ in range(800):
        q = sim.joint_positions()[sim.index.base_cols]
        sim.submit_twist(*base_twist(q))
        m = sim.step_control()
        if m.arrived:
            break
    q = sim.joint_positions()[sim.index.base_cols]
    assert m.arrived and abs(q[2]) <= sim.cfg.arrive_yaw
    assert math.hypot(q[0] - DOCK[0], q[1] - DOCK[1]) < 0.1
    assert sim.keep_out.stops == 0  # the expert's approach stays outside the keep-out


@pytest.mark.slow
def test_the_expert_through_the_executor_runtime_hands_over_and_places(cfg):
    """One seeded episode (about 35 s of sim time): the bridge's expert chunks -> the node's
    Controller (executor: IK in the worker, scheduler, smoothers, safety guard) -> the sim, on
    one clock. Every milestone latches; the base's commanded twist stays within robot.yaml;
    the measured base follows it. The 40-seed figure is `make eval-whole`."""
    from xr1_policy_node.sim_loop.eval.expert_lockstep import ExpertLockstepOptions, evaluate

    t = time.monotonic()
    lines = []
    (o,) = evaluate(ExpertLockstepOptions(sim_config=WHOLE, seeds=(1,)), lines.append)
    print(lines[0], f"({time.monotonic() - t:.0f} s wall)")
    assert o.success, lines
    assert all(o.milestones.values()), o.milestones
    assert o.faults == ()
    b = o.base
    assert 0.05 < b.peak_speed <= 0.5 + 1e-9 and b.peak_yaw_rate <= 1.0 + 1e-9
    assert b.peak_accel <= 1.0 + 1e-6  # robot.yaml base acc
    assert b.track_rms_at_lag < 0.02 and b.lag_s <= 0.1
    assert b.drive_s < 10.0
    # The summary: median and worst over the episodes that measured a figure; a base that
    # never drove (the pick-and-place task's, BasePath's NaN) shows "-", with no NaN warning.
    import dataclasses
    import warnings

    from xr1_policy_node.sim_loop.eval.expert_lockstep import BasePath, summary

    parked = dataclasses.replace(o, base=BasePath())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        both, alone = summary([o, parked], (0.5, 0.5, 1.0)), summary([parked], (0.5, 0.5, 1.0))
    assert f"| lag s | {b.lag_s:.3f} | {b.lag_s:.3f} |" in both
    assert "| lag s | - | - |" in alone and "| 1 | 1 / 1 |" in alone


def test_bridge_reports_keep_out_stops_on_its_topic():
    """The bridge with the whole task: a twist into the table stops the base short of it, and
    /sim/base_safety says so (latched JSON), as a safety scanner's status would."""
    import rclpy
    from geometry_msgs.msg import Twist
    from sim_rosprobe import Probe, start_bridge, stop_bridge
    from std_msgs.msg import String

    from sim_bridge.node import LATCHED_QOS

    proc = start_bridge("--config", WHOLE, "--speed", "3", "--no-cameras")
    probe = Probe()
    safety: list[dict] = []
    probe.node.create_subscription(String, "/sim/base_safety",
                                   lambda m: probe._add(safety, json.loads(m.data)), LATCHED_QOS)
    log = ""
    try:
        probe.wait_for(lambda: probe.joint_states and probe.task, 60, "bridge start")
        assert probe.task[-1]["task"] == "handover"
        probe.wait_for(lambda: safety, 30, "the first /sim/base_safety")
        assert safety[-1]["stopped"] is False and safety[-1]["keep_out"] == 0.04
        probe.wait_for(lambda: probe.pub_twist.get_subscription_count() > 0, 30, "subscribed")
        t0 = probe.sim_time()
        while probe.sim_time() - t0 < 4.0 and not (safety and safety[-1]["stopped"]):
            tw = Twist()
            tw.linear.x = 0.45
            probe.pub_twist.publish(tw)
            time.sleep(0.02)
        probe.wait_for(lambda: safety[-1]["stopped"], 10, "a keep-out stop")
        stop = safety[-1]
        assert stop["stops"] == 1 and 0.035 <= stop["clearance"] <= 0.07, stop
        probe.wait_for(lambda: probe.stats and probe.stats[-1].get("keep_out_stops") == 1, 10,
                       "the stop in /sim/stats")
    finally:
        probe.close()
        log = stop_bridge(proc)
        if rclpy.ok():
            rclpy.try_shutdown()
    assert "base keep-out: stopped the base" in log


@pytest.mark.slow
def test_an_instruction_naming_an_absent_colour_stays_within_limits(cfg, tmp_path):
    """'put the blue cube in the bin' on the handover scene, served by a model that answers
    with noise (a tiny random checkpoint, actions denormalised with std 1: twists of metres per
    second, EE jumps of metres) through the node's combined runtime in lock step: every command
    within robot.yaml's limits, no twist the bridge would reject, the base never inside the
    keep-out."""
    from sim_bridge.commands import TrajectoryPoint
    from sim_bridge.render import CameraRenderer
    from xr1_policy_node.kinematics import RobotDescription
    from xr1_policy_node.kinematics.names import CAMERAS
    from xr1_policy_node.model import get_preset, init_checkpoint
    from xr1_policy_node.runtime.config import NodeConfig
    from xr1_policy_node.runtime.controller import Controller
    from xr1_policy_node.runtime.inline_worker import InlineWorker
    from xr1_policy_node.runtime.jobs import PolicySpec
    from xr1_policy_node.runtime.motion import MotionStage
    from xr1_policy_node.runtime.supervisor import WorkerSupervisor

    robot_yaml = str(cfg.resolve(cfg.robot_yaml))
    desc = RobotDescription.load(robot_yaml)
    ckpt = str(tmp_path / "noisy")
    init_checkpoint(get_preset("tiny").replace(state_dim=desc.state_layout.dim,
                                               action_dim=desc.action_layout.dim), 0, ckpt,
                    action_std=1.0)
    sim = SimCore(cfg)
    renderer = CameraRenderer(sim.model, cfg.camera_width, cfg.camera_height, dict(CAMERAS))
    node_cfg = NodeConfig(worker="thread", checkpoint=ckpt, image_width=cfg.camera_width,
                          image_height=cfg.camera_height)
    clock = [0.0]
    worker = InlineWorker(PolicySpec(robot_description=robot_yaml, checkpoint=ckpt, device="cpu"),
                          lambda: clock[0], 0.1)
    ctl = Controller(node_cfg, MotionStage(desc, node_cfg.control_dt),
                     WorkerSupervisor(lambda: worker, 10.0, 120.0))
    names = list(sim.index.position_joints)
    pidx = desc.indices(tuple(names))
    lo, hi = np.array(desc.limits.lower)[pidx], np.array(desc.limits.upper)[pidx]
    vmax = np.array(desc.safety.base_vel)
    sim.reset(seed=5)
    t0 = clock[0] = sim.time
    ctl.tick(t0)
    ctl.on_instruction(b"put the blue cube in the bin", t0)
    next_frame, twists, clearance = t0, [], []
    try:
        while sim.time - t0 < 3.0:
            t = clock[0] = sim.time
            ctl.on_joint_state(sim.joint_positions(), t, t)
            if t >= next_frame - 1e-9:
                for key, image in renderer.render(sim.snapshot()).items():
                    ctl.on_image(key, image, t, t)
                next_frame += 1.0 / cfg.camera_rate_hz
            cmd = ctl.tick(t)
            if cmd is not None:
                q = cmd.positions[pidx]
                assert np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)
                twists.append(np.asarray(cmd.base_twist))
                sim.submit_trajectory(names, [TrajectoryPoint(list(q), list(cmd.velocities[pidx]),
                                                              (), 0.02)], start_time=t)
                sim.submit_twist(*(float(v) for v in cmd.base_twist))
            sim.step_control()
            clearance.append(sim.keep_out.clearance)
    finally:
        renderer.close()
    twists = np.array(twists)
    assert len(twists) > 150 and np.abs(twists).max() > 0.05  # the noise did drive the base
    assert np.all(np.abs(twists) <= vmax + 1e-9)
    assert sim.rejections.total == 0, sim.rejections.counts
    assert min(clearance) >= cfg.base_keep_out - 0.005
    assert ctl.status(sim.time).clamps_total > 0  # the node clamped what the model asked


def test_milestones_stay_json_with_every_one_latched(sim):
    """The bridge publishes /sim/milestones as JSON every change: numpy scalars would break it
    (a numpy bool from the cube's height once stopped the bridge at the handover)."""
    sim.reset(seed=0)
    m = sim.task.milestones
    sim.task.first_arm = "left"
    m.both_held = True
    sim.task.cube_pose = lambda data, color: (np.array([0.4, 0.0, 1.0]), np.eye(3))
    sim.task._touching = lambda data, color, side: (side == "right", side == "right")
    sim.task.update(sim.data)
    d = json.loads(m.to_json())
    assert d["handed_over"] is True and isinstance(d["arrived"], bool)

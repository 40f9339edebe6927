"""The sim core without ROS: scene, determinism, joint states, commands, watchdog."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import yaml

from sim_bridge.commands import TrajectoryPoint
from sim_bridge.config import SimConfig, load_config
from sim_bridge.sim import SimCore
from sim_bridge.task import sample_episode


def test_config_file_loads_and_matches_the_defaults():
    cfg = load_config(SimConfig().resolve("config/sim.yaml"))
    assert cfg == SimConfig()


def test_scene_compiles_and_steps_without_warnings(sim: SimCore):
    sim.run_for(1.0)
    warnings = [w.number for w in sim.data.warning]
    assert sum(warnings) == 0, f"MuJoCo warnings: {warnings}"
    assert np.isfinite(sim.data.qpos).all()


def test_joint_states_match_qpos_in_yaml_order(sim: SimCore):
    order = yaml.safe_load(sim.cfg.resolve(sim.cfg.robot_yaml).read_text())["joint_order"]
    sim.run_for(0.3)
    js = sim.joint_state()
    assert list(js.names) == order
    for name, q, v in zip(js.names, js.position, js.velocity, strict=True):
        jid = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert q == sim.data.qpos[sim.model.jnt_qposadr[jid]]
        assert v == sim.data.qvel[sim.model.jnt_dofadr[jid]]
    assert js.stamp == pytest.approx(0.3)


def test_same_seed_same_trajectory_and_episodes_vary(cfg: SimConfig):
    a, b = SimCore(cfg), SimCore(cfg)
    for s in (a, b):
        s.submit_twist(0.2, 0.0, 0.3)
        s.submit_trajectory(["left_arm_joint1"], [TrajectoryPoint([0.6], (), (), 0.5)])
        s.run_for(1.0)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    specs = [sample_episode(cfg, k) for k in range(20)]
    assert sample_episode(cfg, 3) == specs[3]
    assert len({(s.cubes["red"].x, s.target) for s in specs}) == 20
    assert {s.target for s in specs} == {"red", "green"}
    for s in specs:
        for p in s.cubes.values():
            assert cfg.cube_x_min <= p.x <= cfg.cube_x_max
            assert cfg.cube_y_min <= p.y <= cfg.cube_y_max
            assert abs(p.yaw) <= cfg.cube_yaw_range
        r, g = s.cubes["red"], s.cubes["green"]
        assert math.hypot(r.x - g.x, r.y - g.y) >= cfg.cube_min_separation


def test_reset_places_the_objects_of_the_episode(sim: SimCore):
    spec = sim.reset(seed=7)
    for color, pose in spec.cubes.items():
        pos, _ = sim.task.cube_pose(sim.data, color)
        np.testing.assert_allclose(pos[:2], (pose.x, pose.y), atol=1e-9)
    assert spec.instruction == f"put the {spec.target} cube in the bin"
    assert sim.reset(seed=7, target="red").target == "red"


def test_trajectory_stream_drives_a_joint_to_its_target(sim: SimCore):
    """A single-point stream at the control rate (as a JTC client sends it)."""
    j = sim.index.position_joints.index("left_arm_joint4")
    col = list(sim.index.joint_order).index("left_arm_joint4")
    start = sim.joint_positions()[col]
    target = start + 0.5
    for k in range(200):  # 2 s at 100 Hz, ramping in 1 s, each point 10 ms ahead
        q = start + (target - start) * min(1.0, (k + 1) / 100)
        sim.submit_trajectory(["left_arm_joint4"], [TrajectoryPoint([q], (), (), 0.01)])
        sim.step_control()
    assert sim.follower.setpoint[j] == pytest.approx(target)
    assert sim.joint_positions()[col] == pytest.approx(target, abs=0.01)


def test_multi_point_trajectory_with_velocities(sim: SimCore):
    col = list(sim.index.joint_order).index("head_pan")
    pts = [TrajectoryPoint([0.3], [0.5], (), 0.6), TrajectoryPoint([0.4], [0.0], (), 1.2)]
    assert sim.submit_trajectory(["head_pan"], pts) is not None
    sim.run_for(2.0)
    assert sim.joint_positions()[col] == pytest.approx(0.4, abs=0.01)


def test_cmd_vel_moves_the_base_in_its_own_frame(sim: SimCore):
    idx = sim.index
    x, y, yaw = (idx.qpos_adr[c] for c in idx.base_cols)
    for _ in range(round(math.pi / 2 / 0.5 / sim.control_dt)):  # turn 90 deg at 0.5 rad/s
        sim.submit_twist(0.0, 0.0, 0.5)
        sim.step_control()
    sim.submit_twist(0.0, 0.0, 0.0)
    sim.run_for(0.5)
    assert sim.data.qpos[yaw] == pytest.approx(math.pi / 2, abs=0.03)
    x0, y0 = sim.data.qpos[x], sim.data.qpos[y]
    for _ in range(200):  # 2 s forward at 0.2 m/s: the base faces +y now
        sim.submit_twist(0.2, 0.0, 0.0)
        sim.step_control()
    sim.submit_twist(0.0, 0.0, 0.0)
    sim.run_for(0.5)
    assert sim.data.qpos[y] - y0 == pytest.approx(0.4, abs=0.02)
    assert abs(sim.data.qpos[x] - x0) < 0.02


def test_watchdog_stops_the_base_and_holds_the_arm(sim: SimCore):
    idx = sim.index
    bx = idx.qpos_adr[idx.base_cols[0]]
    sim.submit_twist(0.3, 0.0, 0.0)
    sim.run_for(2.0)  # no further command: stops after watchdog_timeout_ms
    moved = sim.data.qpos[bx]
    assert sim.watchdog.base_trips == 1
    assert 0.3 * 0.4 < moved < 0.3 * 0.7
    sim.run_for(1.0)
    assert sim.data.qpos[bx] == pytest.approx(moved, abs=1e-3)
    # a long trajectory is not cut by the watchdog; silence after its end trips it once
    sim.submit_trajectory(["head_tilt"], [TrajectoryPoint([0.5], (), (), 1.5)])
    sim.run_for(1.6)
    assert sim.watchdog.arm_trips == 0
    sim.run_for(1.0)
    assert sim.watchdog.arm_trips == 1
    col = list(idx.joint_order).index("head_tilt")
    assert sim.joint_positions()[col] == pytest.approx(0.5, abs=0.01)


def test_malformed_commands_are_rejected_counted_and_the_robot_holds(sim: SimCore):
    sim.run_for(0.5)
    hold = sim.joint_positions()
    n = sim.index.position_joints
    bad = [
        (["nonexistent_joint"], [TrajectoryPoint([0.0], (), (), 0.1)]),
        (["left_arm_joint1"], [TrajectoryPoint([math.nan], (), (), 0.1)]),
        (["left_arm_joint1"], [TrajectoryPoint([math.inf], (), (), 0.1)]),
        (["left_arm_joint1"], [TrajectoryPoint([99.0], (), (), 0.1)]),
        (list(n), [TrajectoryPoint([0.0], (), (), 0.1)]),
        (["left_arm_joint1"], [TrajectoryPoint([0.1], (), (), 0.2),
                               TrajectoryPoint([0.2], (), (), 0.1)]),
        (["base_x"], [TrajectoryPoint([1.0], (), (), 0.1)]),
    ]
    for names, pts in bad:
        assert sim.submit_trajectory(names, pts) is None
        sim.run_for(0.05)
    assert sim.submit_trajectory(["left_arm_joint1"], [TrajectoryPoint([0.1], (), (), 0.1)],
                                 start_time=sim.time + 100.0) is None
    assert sim.submit_twist(math.nan, 0.0, 0.0) is None
    assert sim.submit_twist(5.0, 0.0, 0.0) is None
    sim.run_for(0.5)
    assert sim.rejections.total == len(bad) + 3
    assert set(sim.rejections.counts) == {
        "unknown_joint", "non_finite", "out_of_range", "malformed", "bad_timing",
        "velocity_joint"}
    assert sim.accepted == 0
    np.testing.assert_allclose(sim.joint_positions(), hold, atol=2e-3)


def test_joints_never_leave_their_range_under_random_commands(sim: SimCore):
    rng = np.random.default_rng(0)
    names = list(sim.index.position_joints)
    lo, hi = sim.index.lower[sim.index.position_mask], sim.index.upper[sim.index.position_mask]
    for _ in range(60):
        q = rng.uniform(lo, hi)  # valid targets anywhere in the range, at full speed ...
        u = rng.random()
        if u < 0.3:  # ... or one joint beyond a limit
            j = rng.integers(len(q))
            q[j] = (hi[j] if rng.random() < 0.5 else lo[j]) + rng.choice([-1, 1]) * 0.3
        elif u < 0.45:  # ... or not a number
            q[rng.integers(len(q))] = rng.choice([math.nan, math.inf, -math.inf])
        sim.submit_trajectory(names, [TrajectoryPoint(list(q), (), (), 0.05)])
        sim.run_for(0.05)
        pos = sim.joint_positions()[sim.index.position_mask]
        assert np.all(pos >= lo - 0.02) and np.all(pos <= hi + 0.02)
    assert sim.rejections.total > 0 and sim.accepted > 0


def _late_stream(sim: SimCore, brake_s: float, late_s: float = 0.05) -> tuple[float, float]:
    """A ramp streamed as the node sends it (command_knots: lead 0.02 s, velocities), every
    command stamped `late_s` before the sim's time, as a node whose /clock lags the sim's
    would. (setpoint, target) at the end."""
    from xr1_msgs_py.command import command_knots

    j = sim.index.position_joints.index("left_arm_joint4")
    start = float(sim.follower.setpoint[j])
    target, speed = start + 0.4, 0.4  # rad, rad/s: 1 s of ramp
    for k in range(150):
        t = k * 0.01
        q = start + min(speed * t, target - start)
        v = speed if speed * t < target - start else 0.0
        knots = command_knots([q], [v], 0.02, brake_s, [-3.0], [3.0])
        sim.submit_trajectory(["left_arm_joint4"],
                              [TrajectoryPoint(list(p), list(vel), (), tf) for p, vel, tf in knots],
                              start_time=sim.time - late_s)
        sim.step_control()
    return float(sim.follower.setpoint[j]), target


def test_a_late_command_with_a_rest_point_is_followed_where_a_single_point_is_rejected(cfg):
    """JTC rejects a trajectory that ended before it arrived: a node 50 ms behind the sim's
    clock loses every single-point command of 20 ms lead; the rest point 0.1 s after it keeps
    them (node parameter command_brake_s)."""
    single = SimCore(cfg)
    single.reset(seed=0)
    held, target = _late_stream(single, brake_s=0.0)
    assert single.rejections.counts.get("bad_timing", 0) == 150 and single.accepted == 0
    assert held == pytest.approx(target - 0.4, abs=1e-6)  # it never moved
    braked = SimCore(cfg)
    braked.reset(seed=0)
    reached, target = _late_stream(braked, brake_s=0.1)
    assert braked.rejections.total == 0 and braked.accepted == 150
    assert reached == pytest.approx(target, abs=0.01)


def test_command_knots_brake_to_rest_within_the_joint_range():
    from xr1_msgs_py.command import command_knots

    (p1, v1, t1), (p2, v2, t2) = command_knots([0.5, 1.0], [0.4, 2.0], 0.02, 0.1,
                                               [-1.0, -1.0], [1.0, 1.05])
    assert (t1, t2) == (0.02, pytest.approx(0.12))
    np.testing.assert_allclose(p2, [0.52, 1.05])  # 0.5 + 0.4 * 0.05; the second clipped
    np.testing.assert_array_equal(v2, [0.0, 0.0])
    assert len(command_knots([0.5], [0.4], 0.02)) == 1  # brake_s 0: the point alone

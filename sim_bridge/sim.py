"""The simulation core: MuJoCo physics, commands, watchdog and task, without ROS.

Single-threaded by design; the ROS node serialises access with a lock. Deterministic: the same
config, seed and command sequence (at the same sim times) give the same trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from sim_bridge.commands import (
    CommandRejected,
    JointLimits,
    RejectionLog,
    Trajectory,
    TrajectoryPoint,
    Twist,
    validate_trajectory,
    validate_twist,
)
from sim_bridge.config import SimConfig
from sim_bridge.follower import TrajectoryFollower
from sim_bridge.keep_out import Footprint, KeepOut
from sim_bridge.robot import RobotIndex, RobotSpec
from sim_bridge.task import EpisodeSpec, Milestones, PickPlaceTask
from sim_bridge.task_handover import HandoverTask
from sim_bridge.watchdog import Watchdog
from xr1_policy_node.kinematics.names import BASE_JOINTS

MAX_STAMP_AHEAD = 5.0  # s: a trajectory stamped further in the future is rejected


@dataclass(frozen=True)
class JointStateSample:
    stamp: float  # sim s
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class Snapshot:
    """Everything a renderer needs to draw the scene at one instant."""

    time: float
    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray


class SimCore:
    """Robot + task scene, stepped in control periods."""

    def __init__(self, cfg: SimConfig) -> None:
        self.cfg = cfg
        scene = cfg.resolve(cfg.scene_file)
        if not scene.is_file():
            raise FileNotFoundError(f"sim config: scene_file not found: {scene}")
        self.model = mujoco.MjModel.from_xml_path(str(scene))
        self.model.opt.timestep = cfg.physics_timestep
        self.data = mujoco.MjData(self.model)
        self.robot = RobotSpec.load(cfg.resolve(cfg.robot_yaml))
        self.index = RobotIndex.build(self.model, self.robot)
        self.task = (HandoverTask if cfg.task == "handover" else PickPlaceTask)(self.model, cfg)
        pmask = self.index.position_mask
        self._pos_cols = np.flatnonzero(pmask)
        pos_names = self.index.position_joints
        lower, upper = self.index.lower[pmask], self.index.upper[pmask]
        self.limits = JointLimits(
            dict(zip(pos_names, lower, strict=True)),
            dict(zip(pos_names, upper, strict=True)),
            {n: self.robot.velocity[n] for n in pos_names},
        )
        self.substeps = max(1, round(1.0 / (cfg.control_rate_hz * cfg.physics_timestep)))
        self.control_dt = self.substeps * cfg.physics_timestep
        self.follower = TrajectoryFollower(
            pos_names, np.zeros(len(pos_names)), lower, upper,
            np.array([self.robot.velocity[n] for n in pos_names]))
        self.twist = Twist(0.0, 0.0, 0.0)
        self._base_twist = (0.0, 0.0, 0.0)  # the twist applied this period (after the keep-out)
        self.keep_out = (KeepOut(Footprint.from_model(self.model), cfg.base_keep_out,
                                 max(cfg.base_keep_out_lookahead, self.control_dt))
                         if cfg.base_keep_out > 0 else None)
        self.watchdog = Watchdog(cfg.watchdog_timeout_ms / 1000.0)
        self.rejections = RejectionLog()
        self.accepted = 0
        self.episode_id = -1
        self.spec: EpisodeSpec | None = None
        self.reset()

    # --- episodes ---
    def reset(self, seed: int | None = None, target: str | None = None) -> EpisodeSpec:
        """Start the next episode: robot at home, objects drawn from (seed, episode id)."""
        self.episode_id += 1
        spec = self.task.sample(self.episode_id, seed, target)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        home = np.clip(self.robot.home_vector(), self.index.lower, self.index.upper)
        d.qpos[self.index.qpos_adr] = home
        # the mimic fingers start where their equality constraint puts them
        for side in ("left", "right"):
            mid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_gripper_mimic")
            gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_gripper")
            if mid >= 0 and gid >= 0:
                d.qpos[m.jnt_qposadr[mid]] = 0.5 * d.qpos[m.jnt_qposadr[gid]]
        self.task.apply(d, spec)
        mujoco.mj_forward(m, d)
        self.follower.hold(home[self._pos_cols])
        self.twist = Twist(0.0, 0.0, 0.0)
        self.watchdog.reset(d.time)
        self.spec = spec
        return spec

    # --- commands ---
    @property
    def time(self) -> float:
        return float(self.data.time)

    def submit_trajectory(
        self,
        joint_names: list[str],
        points: list[TrajectoryPoint],
        start_time: float | None = None,
    ) -> Trajectory | None:
        """Validate and start a trajectory; a rejected one is counted and the robot holds."""
        try:
            traj = validate_trajectory(
                joint_names, points, self.limits, BASE_JOINTS, start_time,
                self.cfg.position_tolerance)
        except CommandRejected as err:
            self.rejections.record(err)
            self.follower.hold()  # stop where the setpoint is: no half-valid motion
            return None
        try:
            self._check_timing(traj)
        except CommandRejected as err:
            self.rejections.record(err)
            self.follower.hold()
            return None
        self.follower.accept(traj, self.time)
        self.watchdog.arm_command(self.time, self.follower.end_time)
        self.accepted += 1
        return traj

    def _check_timing(self, traj: Trajectory) -> None:
        """A header stamp far from sim time is a sender on another clock (use_sim_time?)."""
        if traj.start_time is None or traj.times.size == 0:
            return
        now = self.time
        if traj.start_time > now + MAX_STAMP_AHEAD:
            raise CommandRejected(
                "bad_timing", f"trajectory starts at {traj.start_time:.3f} s, "
                f"{traj.start_time - now:.1f} s after sim time {now:.3f} s (sender not on sim time?)")
        if traj.start_time + traj.times[-1] < now:
            raise CommandRejected(
                "bad_timing", f"trajectory ended at {traj.start_time + traj.times[-1]:.3f} s, "
                f"before sim time {now:.3f} s")

    def submit_twist(self, vx: float, vy: float, wz: float) -> Twist | None:
        """Validate a base-frame twist; a rejected one is counted and the base stops."""
        try:
            twist = validate_twist(vx, vy, wz, self.robot.base_vel)
        except CommandRejected as err:
            self.rejections.record(err)
            self.twist = Twist(0.0, 0.0, 0.0)
            return None
        self.twist = twist
        self.watchdog.base_command(self.time)
        self.accepted += 1
        return twist

    # --- stepping ---
    def _apply_controls(self) -> None:
        d, idx = self.data, self.index
        setpoint = self.follower.update(self.time)
        d.ctrl[idx.actuator_id[self._pos_cols]] = setpoint
        x, y, yaw = (float(v) for v in d.qpos[idx.qpos_adr[idx.base_cols]])
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy, wz = self._base_twist
        # base-frame twist -> world-frame joint velocities (REP-103, the sim's job)
        d.ctrl[idx.actuator_id[idx.base_cols]] = (c * vx - s * vy, s * vx + c * vy, wz)

    def step_control(self) -> Milestones:
        """Advance one control period: watchdog, commands, physics substeps, task."""
        trip_arm, trip_base = self.watchdog.check(self.time)
        if trip_arm:  # freeze the setpoint (a gripper holding a cube keeps squeezing)
            self.follower.hold()
        if trip_base:
            self.twist = Twist(0.0, 0.0, 0.0)
        t = self.twist
        self._base_twist = (t.vx, t.vy, t.wz)
        if self.keep_out is not None:  # the safety scanner: once per control period
            idx = self.index
            x, y, yaw = (float(v) for v in self.data.qpos[idx.qpos_adr[idx.base_cols]])
            self._base_twist = self.keep_out.filter(x, y, yaw, t.vx, t.vy, t.wz)
        for _ in range(self.substeps):
            self._apply_controls()
            mujoco.mj_step(self.model, self.data)
        return self.task.update(self.data)

    def run_for(self, seconds: float) -> Milestones:
        """Step whole control periods for `seconds` of sim time (no new commands)."""
        m = self.task.milestones
        for _ in range(round(seconds / self.control_dt)):
            m = self.step_control()
        return m

    # --- state out ---
    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self.index.qpos_adr].copy()

    def joint_state(self) -> JointStateSample:
        d, idx = self.data, self.index
        return JointStateSample(
            self.time,
            idx.joint_order,
            d.qpos[idx.qpos_adr].copy(),
            d.qvel[idx.dof_adr].copy(),
            d.qfrc_actuator[idx.dof_adr].copy(),
        )

    def snapshot(self) -> Snapshot:
        d = self.data
        return Snapshot(self.time, d.qpos.copy(), d.mocap_pos.copy(), d.mocap_quat.copy())

    def stats(self) -> dict[str, object]:
        return {
            "time": self.time,
            "episode_id": self.episode_id,
            "accepted": self.accepted,
            "rejected": self.rejections.total,
            "rejected_by_reason": dict(self.rejections.counts),
            "last_rejection": self.rejections.last_reason,
            "rate_limited_updates": self.follower.rate_limited,
            "watchdog_arm_trips": self.watchdog.arm_trips,
            "watchdog_base_trips": self.watchdog.base_trips,
            **({} if self.keep_out is None else {
                "keep_out_stops": self.keep_out.stops,
                "keep_out_stopped": self.keep_out.stopped,
                "base_clearance": self.keep_out.clearance}),
        }

"""ROS 2 wiring of the xr1 policy node: parameters, topics and timers around runtime.Controller.

Roles (config ``role``): "combined" (inference + execution in one node), "inference" (publishes
/xr1/action_chunk only), "executor" (consumes /xr1/action_chunk, drives the robot). Same code;
split deployment is just two nodes on the DDS network.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from xr1_msgs.msg import ActionChunk, PolicyStatus

from xr1_msgs_py import qos, topics
from xr1_msgs_py.chunk import ActionChunkData, chunk_to_msg, msg_to_chunk
from xr1_msgs_py.errors import MessageError
from xr1_msgs_py.image import image_to_numpy
from xr1_msgs_py.joint_state import JointArrays, joint_state_to_numpy
from xr1_msgs_py.stamps import sec_to_stamp, stamp_to_sec
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.control_thread import ControlThread
from xr1_policy_node.runtime.controller import Command, Controller, ExternalChunk
from xr1_policy_node.runtime.jobs import PolicySpec
from xr1_policy_node.runtime.modes import Mode, StatusSnapshot
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import CAMERA_KEYS
from xr1_policy_node.runtime.supervisor import WorkerSupervisor
from xr1_policy_node.runtime.worker import ProcessWorker, ThreadWorker

NODE_NAME = "xr1_policy_node"
CLOCK_STALL_S = 1.0  # wall seconds without the node clock moving = a stalled /clock
REPO_ROOT = Path(__file__).resolve().parent.parent


def resolve_path(path: str) -> str:
    """Relative paths in the config resolve against the repository root, then the cwd."""
    p = Path(path)
    if p.is_absolute() or not path or p.exists():
        return path
    return str(REPO_ROOT / p)


def make_supervisor(cfg: NodeConfig, desc_path: str) -> WorkerSupervisor:
    spec = PolicySpec(robot_description=desc_path, checkpoint=resolve_path(cfg.checkpoint),
                      scripted=cfg.scripted_policy, extra_delay_s=cfg.inference_extra_delay_s,
                      solve_only=cfg.role == "executor", torch_threads=cfg.torch_threads,
                      nice=cfg.worker_nice)
    keys = () if cfg.role == "executor" else CAMERA_KEYS

    def factory():
        if cfg.worker == "thread":
            return ThreadWorker(spec)
        return ProcessWorker(spec, keys, (cfg.image_height, cfg.image_width))

    return WorkerSupervisor(factory, cfg.inference_timeout_s, cfg.worker_start_timeout_s)


class PolicyNode(Node):
    def __init__(self, cfg: NodeConfig, node_name: str = NODE_NAME) -> None:
        super().__init__(node_name, parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, cfg.use_sim_time)])
        from xr1_policy_node.kinematics import RobotDescription

        self.cfg = cfg = _declare(self, cfg)
        desc_path = resolve_path(cfg.robot_description)
        desc = RobotDescription.load(desc_path)
        self._names = tuple(desc.joint_order)
        self._pos_names = list(desc.position_joints)
        self._pidx = desc.indices(desc.position_joints)
        self._layout = str(desc.action_layout.version)
        self._lock = threading.Lock()  # callbacks of different groups share the controller
        self.ctl = Controller(cfg, MotionStage(desc, cfg.control_dt),
                              make_supervisor(cfg, desc_path), layout_version=self._layout)
        drives = cfg.role != "inference"
        inputs = MutuallyExclusiveCallbackGroup()
        control = MutuallyExclusiveCallbackGroup()  # the 100 Hz timer alone
        status = MutuallyExclusiveCallbackGroup()

        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joint_state,
                                 qos.SENSOR_QOS, callback_group=inputs)
        if cfg.role != "executor":
            for key, topic in topics.CAMERAS.items():
                self.create_subscription(Image, topic, lambda m, k=key: self._on_image(k, m),
                                         qos.SENSOR_QOS, callback_group=inputs)
        # raw=True: invalid UTF-8 must reach our validator, not raise inside rclpy.
        self.create_subscription(String, topics.INSTRUCTION, self._on_instruction,
                                 qos.INSTRUCTION_QOS, callback_group=inputs, raw=True)
        self.create_subscription(Bool, topics.ESTOP, self._on_estop, qos.ESTOP_QOS,
                                 callback_group=control)
        self._traj_pub = self._twist_pub = self._chunk_pub = None
        if drives:
            self._traj_pub = self.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY,
                                                   qos.COMMAND_QOS)
            self._twist_pub = self.create_publisher(Twist, topics.CMD_VEL, qos.COMMAND_QOS)
        if cfg.role == "executor":
            self.create_subscription(ActionChunk, topics.ACTION_CHUNK, self._on_chunk,
                                     qos.CHUNK_QOS, callback_group=inputs)
        else:
            self._chunk_pub = self.create_publisher(ActionChunk, topics.ACTION_CHUNK,
                                                    qos.CHUNK_QOS)
        self._status_pub = self.create_publisher(PolicyStatus, topics.STATUS, qos.STATUS_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos.DIAGNOSTICS_QOS)
        self._control_thread: ControlThread | None = None
        if cfg.use_sim_time:
            self.create_timer(cfg.control_dt, self._on_control, callback_group=control)
        else:  # wall clock: a thread of its own, so executor load does not delay the tick
            self._control_thread = ControlThread(cfg.control_dt, self._on_control,
                                                 self._on_control_error, cfg.control_priority)
        # Status on the steady clock: it keeps reporting when /clock stops (sim gone).
        self.create_timer(1.0 / cfg.status_rate_hz, self._on_status, callback_group=status,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._clock_seen = (self._now(), time.monotonic())
        self._last_mode: Mode | None = None
        self._last_faults: tuple[str, ...] = ()
        self.get_logger().info(
            f"role={cfg.role} worker={cfg.worker} dry_run={cfg.dry_run} "
            f"control={cfg.control_rate_hz:g} Hz chunk={cfg.chunk_rate_hz:g} Hz "
            f"k={cfg.trigger_remaining} prefix<={cfg.max_prefix_steps} "
            f"policy={cfg.scripted_policy or cfg.checkpoint or '-'}")

    # ------------------------------------------------------------------ helpers
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _stamp(self, header, now: float) -> float:
        return now if self.cfg.time_base == "receive" else stamp_to_sec(header.stamp)

    # ------------------------------------------------------------------ inputs
    def _on_image(self, key: str, msg: Image) -> None:
        now = self._now()
        try:
            arr = np.array(image_to_numpy(msg, "rgb8"))  # copy: the message is reused
        except MessageError as e:
            with self._lock:
                self.ctl.on_bad_input(key, f"bad_image:{key}", str(e), now)
            return
        with self._lock:
            self.ctl.on_image(key, arr, self._stamp(msg.header, now), now)

    def _on_joint_state(self, msg: JointState) -> None:
        now = self._now()
        try:
            q = joint_state_to_numpy(msg, self._names).position
        except MessageError as e:
            with self._lock:
                self.ctl.on_bad_input("joint_states", "bad_joint_state", str(e), now)
            return
        with self._lock:
            self.ctl.on_joint_state(q, self._stamp(msg.header, now), now)

    def _on_instruction(self, raw: bytes) -> None:
        from xr1_policy_node.runtime.instruction import InstructionError, cdr_string_payload

        now = self._now()
        try:
            payload = cdr_string_payload(raw)
        except InstructionError as e:
            with self._lock:
                self.ctl.on_bad_input("instruction", e.code, str(e), now)
            self.get_logger().warning(f"instruction rejected: {e}")
            return
        with self._lock:
            what = self.ctl.on_instruction(payload, now)
        self.get_logger().info(f"instruction {what}")

    def _on_estop(self, msg: Bool) -> None:
        now = self._now()
        with self._lock:
            was = self.ctl.estop
            cmd = self.ctl.on_estop(bool(msg.data), now)
        if cmd is not None:
            self._publish_command(cmd)  # at once, not at the next tick
        if was != bool(msg.data):
            self.get_logger().warning("E-STOP latched" if msg.data else "e-stop released")

    def _on_chunk(self, msg: ActionChunk) -> None:
        now = self._now()
        try:
            data = msg_to_chunk(msg)
            ref = _reorder(data.reference, self._names)
        except MessageError as e:
            with self._lock:
                self.ctl.on_bad_input("action_chunk", "bad_chunk", str(e), now)
            return
        with self._lock:
            self.ctl.on_chunk(ExternalChunk(
                actions=np.asarray(data.actions), stamp=data.stamp, chunk_id=data.chunk_id,
                episode_id=data.episode_id, step_dt=data.step_dt, reference_q=ref,
                prefix_length=data.prefix_length, source=data.source,
                inference_latency=data.inference_latency,
                layout_version=data.layout_version), now)

    # ------------------------------------------------------------------ outputs
    def _on_control(self) -> None:
        now = self._now()
        with self._lock:
            cmd = self.ctl.tick(now)
            chunks, self.ctl.published_chunks = self.ctl.published_chunks, []
        if cmd is not None:
            self._publish_command(cmd)
        for ch in chunks:
            self._chunk_pub.publish(chunk_to_msg(ActionChunkData(
                actions=ch.actions, stamp=ch.stamp, chunk_id=ch.chunk_id,
                episode_id=ch.episode_id, step_dt=ch.step_dt,
                layout_version=self._layout,
                reference=JointArrays(self._names, ch.reference_q, stamp=ch.stamp),
                prefix_length=ch.prefix_length, source=ch.source,
                inference_latency=ch.inference_latency)))

    def start(self) -> None:
        """Start ticking (wall clock); call once the node is added to its executor."""
        if self._control_thread is not None:
            self._control_thread.start()
            if self._control_thread.priority_error:
                self.get_logger().warning(f"control thread at normal priority: "
                                          f"{self._control_thread.priority_error}")
            elif self._control_thread.realtime:
                self.get_logger().info(f"control thread SCHED_FIFO "
                                       f"{self._control_thread.priority}")

    def _on_control_error(self, e: BaseException) -> None:
        self.get_logger().error(f"control tick failed: {type(e).__name__}: {e}")

    def _publish_command(self, cmd: Command) -> None:
        if self.cfg.dry_run or self._traj_pub is None:
            return
        traj = JointTrajectory()
        if self.cfg.time_base == "stamp":
            # Node and robot share a clock (sim time, or synced): the command is stamped with
            # the tick it was computed at (JTC: start time). Otherwise 0 = "start now".
            traj.header.stamp = sec_to_stamp(cmd.stamp)
        traj.joint_names = self._pos_names
        point = JointTrajectoryPoint()
        point.positions = cmd.positions[self._pidx].tolist()
        point.velocities = cmd.velocities[self._pidx].tolist()
        lead = self.cfg.command_lead_s
        point.time_from_start = Duration(sec=int(lead), nanosec=int((lead % 1) * 1e9))
        traj.points = [point]
        self._traj_pub.publish(traj)
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.angular.z = (float(v) for v in cmd.base_twist)
        self._twist_pub.publish(tw)

    def _on_status(self) -> None:
        now = self._now()
        with self._lock:
            snap = self.ctl.status(now)
        if now != self._clock_seen[0]:
            self._clock_seen = (now, time.monotonic())
        elif time.monotonic() - self._clock_seen[1] > CLOCK_STALL_S:
            # The node clock stopped (use_sim_time and no /clock): no tick runs, say so.
            snap = dataclasses.replace(snap, mode=Mode.HOLDING,
                                       faults=tuple(sorted({*snap.faults, "clock_stalled"})))
        self._status_pub.publish(status_msg(snap, self.get_clock().now().to_msg()))
        ct = self._control_thread
        self._diag_pub.publish(diagnostics_msg(
            snap, self.get_name(), self.get_clock().now().to_msg(),
            {"control_thread": "timer (sim time)" if ct is None else
             f"SCHED_FIFO {ct.priority}" if ct.realtime else "normal priority"}))
        if snap.mode != self._last_mode or snap.faults != self._last_faults:
            text = (f"mode={snap.mode.name} episode={snap.episode_id} "
                    f"faults={list(snap.faults)} "
                    + " ".join(f"[{k}: {snap.fault_details[k]}]" for k in snap.faults
                               if k in snap.fault_details))
            # rclpy pins a severity per call site: one call per severity.
            if snap.faults:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)
            self._last_mode, self._last_faults = snap.mode, snap.faults

    def hold_and_close(self) -> None:
        """Shutdown: leave the robot holding where it is, then stop the worker."""
        if self._control_thread is not None:
            self._control_thread.stop()  # no tick may follow the hold command
        with self._lock:
            now = self._now()
            cmd = self.ctl.on_estop(True, now) if self.ctl.motion.seeded else None
        if cmd is not None:
            self._publish_command(cmd)
        self.ctl.worker.close()


def _reorder(ref: JointArrays, names: tuple[str, ...]) -> np.ndarray:
    lookup = {n: i for i, n in enumerate(ref.names)}
    missing = [n for n in names if n not in lookup]
    if missing or ref.position is None:
        raise MessageError("xr1_msgs/ActionChunk", "reference_state.name",
                           f"missing joints {missing}")
    return np.array([ref.position[lookup[n]] for n in names])


def status_msg(s: StatusSnapshot, stamp) -> PolicyStatus:
    m = PolicyStatus()
    m.header.stamp = stamp
    m.mode, m.mode_name = int(s.mode), s.mode.name
    m.instruction, m.episode_id = s.instruction, s.episode_id
    m.dry_run, m.estop = s.dry_run, s.estop
    m.chunk_id, m.chunk_step = s.chunk_id, s.chunk_step
    m.chunks_received, m.chunks_dropped = s.chunks_received, s.chunks_dropped
    m.actions_dropped, m.commands_published = s.actions_dropped, s.commands_published
    m.clamps_total = s.clamps_total
    for name in ("preprocess", "inference", "end_to_end"):
        for q in ("p50", "p99"):
            key = f"{name}_latency_{q}"
            setattr(m, key, float(getattr(s, key)))
    m.faults = list(s.faults)
    return m


def diagnostics_msg(s: StatusSnapshot, name: str, stamp, extra: dict | None = None
                    ) -> DiagnosticArray:
    st = DiagnosticStatus()
    st.name = f"{name}: executor"
    st.hardware_id = "xr1"
    if s.mode in (Mode.HOLDING, Mode.ESTOP):
        st.level = DiagnosticStatus.ERROR
    elif s.faults or s.mode == Mode.DEGRADED:
        st.level = DiagnosticStatus.WARN
    else:
        st.level = DiagnosticStatus.OK
    st.message = s.mode.name + (f" ({', '.join(s.faults)})" if s.faults else "")
    values = {
        "mode": s.mode.name, "episode_id": s.episode_id, "instruction": s.instruction,
        "chunks_received": s.chunks_received, "chunks_dropped": s.chunks_dropped,
        "actions_dropped": s.actions_dropped, "commands_published": s.commands_published,
        "clamps_total": s.clamps_total, "chunk_clock_scale": s.chunk_clock_scale,
        "worker_state": s.worker_state, "worker_restarts": s.worker_restarts,
    }
    for key in ("preprocess_latency", "inference_latency", "end_to_end_latency", "obs_to_chunk",
                "control_period"):
        for q in ("p50", "p99"):
            values[f"{key}_{q}"] = getattr(s, f"{key}_{q}")
    values["control_period_max"] = s.control_period_max
    values.update(extra or {})
    for code in s.faults:
        values[f"fault.{code}"] = s.fault_details.get(code, "")
    st.values = [KeyValue(key=k, value=_fmt(v)) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [st]
    return arr


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def _declare(node: Node, cfg: NodeConfig) -> NodeConfig:
    """Declare every config field as a typed ROS parameter; overrides given with --ros-args
    (-p key:=value) win. use_sim_time is rclpy's own (declared by Node itself), so the fields
    are declared here rather than through xr1_msgs_py.params.declare_params."""
    values = {}
    for f in dataclasses.fields(cfg):
        if f.name == "use_sim_time":
            continue
        default = getattr(cfg, f.name)
        value = node.declare_parameter(f.name, default).value
        values[f.name] = float(value) if isinstance(default, float) else value
    return dataclasses.replace(cfg, **values)

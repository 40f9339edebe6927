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
from collections import deque

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from xr1_msgs.msg import ActionChunk, PolicyStatus

from xr1_msgs_py import qos, topics
from xr1_msgs_py.chunk import ActionChunkData, chunk_to_msg, msg_to_chunk
from xr1_msgs_py.errors import MessageError
from xr1_msgs_py.image import image_to_numpy
from xr1_msgs_py.joint_state import JointArrays, joint_state_to_numpy
from xr1_msgs_py.params import declare_params
from xr1_msgs_py.stamps import sec_to_stamp, stamp_to_sec
from xr1_policy_node.paths import resolve_path
from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.control_thread import ControlThread
from xr1_policy_node.runtime.controller import Command, Controller
from xr1_policy_node.runtime.jobs import PolicySpec
from xr1_policy_node.runtime.modes import Mode, StatusSnapshot
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import CAMERA_KEYS
from xr1_policy_node.runtime.supervisor import WorkerSupervisor
from xr1_policy_node.runtime.worker import ProcessWorker, ThreadWorker
from xr1_policy_node.task_action import InstructionActionServer

NODE_NAME = "xr1_policy_node"
BASE_FRAME = "base_link"  # REP-105: the twist is in the robot's base frame
# What `ros2 param set` may change while the node runs (applied between ticks); every other
# parameter is declared read-only and fixed at start-up.
LIVE_PARAMETERS = ("dry_run", "degrade_policy", "trigger_remaining", "max_prefix_steps",
                   "min_chunk_clock_scale")
CLOCK_STALL_S = 1.0  # wall seconds without the node clock moving = a stalled /clock


def make_supervisor(cfg: NodeConfig, desc_path: str, slots: int = 1,
                    camera_topics: dict[str, str] | None = None,
                    camera_node: tuple[str, str] = ("xr1_camera_feed", "/")) -> WorkerSupervisor:
    """The worker of a node; `slots`: robots whose requests one batch holds (fleet role);
    `camera_topics` (resolved names): the process worker subscribes to the cameras itself."""
    spec = PolicySpec(robot_description=desc_path, checkpoint=resolve_path(cfg.checkpoint),
                      scripted=cfg.scripted_policy, extra_delay_s=cfg.inference_extra_delay_s,
                      solve_only=cfg.role == "executor", torch_threads=cfg.torch_threads,
                      nice=cfg.worker_nice, device=cfg.device, dtype=cfg.dtype)
    keys = () if cfg.role == "executor" else CAMERA_KEYS

    def factory():
        if cfg.worker == "thread":
            return ThreadWorker(spec)
        return ProcessWorker(spec, keys, (cfg.image_height, cfg.image_width), slots,
                             camera_topics, camera_node)

    return WorkerSupervisor(factory, cfg.inference_timeout_s, cfg.worker_start_timeout_s)


class PolicyNode(LifecycleNode):
    """A managed node: configure loads the checkpoint and starts the worker; activate starts
    the control tick, so commands flow; deactivate publishes one hold command and stops the
    tick; cleanup stops the worker. `autostart` (the default) runs configure + activate at
    start-up, so `python -m xr1_policy_node` still serves in one step."""

    def __init__(self, cfg: NodeConfig, node_name: str = NODE_NAME) -> None:
        # No constructor override for use_sim_time: rclpy would apply it over the command line.
        super().__init__(node_name)
        from xr1_policy_node.kinematics import RobotDescription

        self.cfg = cfg = declare_params(self, cfg, live=LIVE_PARAMETERS)
        if cfg.role == "fleet":  # set by a ROS parameter: the fleet is a node of its own
            raise ValueError("role fleet: give it to --role or in the --config file")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        refuse_invalid_transitions(self)
        desc_path = resolve_path(cfg.robot_description)
        desc = RobotDescription.load(desc_path)
        self._names = tuple(desc.joint_order)
        self._pos_names = list(desc.position_joints)
        self._pidx = desc.indices(desc.position_joints)
        self._layout = str(desc.action_layout.version)
        self._lock = threading.Lock()  # callbacks of different groups share the controller
        self._desc, self._desc_path = desc, desc_path
        self.ctl: Controller | None = None  # from configure to cleanup
        drives = cfg.role != "inference"
        inputs = MutuallyExclusiveCallbackGroup()
        self._control_group = MutuallyExclusiveCallbackGroup()  # the 100 Hz timer alone
        control = self._control_group
        status = MutuallyExclusiveCallbackGroup()

        self._inputs = ControllerInputs(lambda: self.ctl, self._lock, self._names, self._now,
                                        self._stamp, self.get_logger())
        # Images go to the process worker directly (cameras_in_worker), or through this node.
        self._worker_cameras = (cfg.role != "executor" and cfg.worker == "process"
                                and cfg.cameras_in_worker)
        subscribe_inputs(self, "", self._inputs, self._on_estop, inputs, control,
                         cameras=cfg.role != "executor" and not self._worker_cameras)
        self._traj_pub = self._twist_pub = self._chunk_pub = None
        if drives:
            self._traj_pub = self.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY,
                                                   qos.COMMAND_QOS)
            self._twist_pub = self.create_publisher(TwistStamped if cfg.cmd_vel_stamped else Twist,
                                                    topics.CMD_VEL, qos.COMMAND_QOS)
        if cfg.role == "executor":
            self.create_subscription(ActionChunk, topics.ACTION_CHUNK, self._on_chunk,
                                     qos.CHUNK_QOS, callback_group=inputs)
        else:
            self._chunk_pub = self.create_publisher(ActionChunk, topics.ACTION_CHUNK,
                                                    qos.CHUNK_QOS)
            # Chunks leave on the executor thread, not the control thread: the tick queues
            # them and triggers this guard condition (message conversion off the 100 Hz path).
            self._chunk_queue: deque = deque()
            self._chunk_gc = self.create_guard_condition(self._publish_chunks,
                                                         callback_group=status)
        self._status_pub = self.create_publisher(PolicyStatus, topics.STATUS, qos.STATUS_QOS)
        # An operator's "I have looked": clears latched model faults, inference is retried.
        self.create_service(Trigger, "~/reset_faults", self._on_reset_faults)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos.DIAGNOSTICS_QOS)
        # Where instructions become episodes (the executor of a split pair only runs chunks).
        self._goals = (InstructionActionServer(self, cfg.success_topic)
                       if cfg.role != "executor" else None)
        self._control_thread: ControlThread | None = None
        self._control_timer = None
        self._active = False  # commands are published only while active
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

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg, desc = self.cfg, self._desc
        with self._lock:
            self.ctl = Controller(cfg, MotionStage(desc, cfg.control_dt),
                                  make_supervisor(cfg, self._desc_path, **self._camera_feed()),
                                  layout_version=self._layout)
        self.get_logger().info("configured: worker starting "
                               f"({cfg.scripted_policy or cfg.checkpoint or 'executor'})")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg = self.cfg
        if cfg.use_sim_time:
            self._control_timer = self.create_timer(cfg.control_dt, self._on_control,
                                                    callback_group=self._control_group)
        else:  # wall clock: a thread of its own, so executor load does not delay the tick
            self._control_thread = ControlThread(cfg.control_dt, self._on_control,
                                                 self._on_control_error, cfg.control_priority,
                                                 window=cfg.latency_window)
            self._start_control_thread()
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_ticking()
        self._hold(latch=False)
        self._active = False
        self.get_logger().info("deactivated: robot left holding, no more commands")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_worker()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.hold_and_close()
        return TransitionCallbackReturn.SUCCESS

    def _stop_ticking(self) -> None:
        if self._control_thread is not None:
            self._control_thread.stop()  # no tick may follow the hold command
            self._control_thread = None
        if self._control_timer is not None:
            self.destroy_timer(self._control_timer)
            self._control_timer = None

    def _hold(self, latch: bool = True) -> None:
        """Publish one hold command where the robot is (the e-stop path); `latch=False` undoes
        the latch afterwards unless an e-stop was already engaged, so activate resumes."""
        with self._lock:
            ctl = self.ctl
            if ctl is None:
                return
            engaged = ctl.estop
            cmd = ctl.on_estop(True, self._now()) if ctl.motion.seeded else None
            if not latch and not engaged:
                ctl.on_estop(False, self._now())
        if cmd is not None:
            self._publish_command(cmd)

    def _close_worker(self) -> None:
        with self._lock:
            ctl, self.ctl = self.ctl, None
        if ctl is not None:
            ctl.worker.close()

    # ------------------------------------------------------------------ helpers
    def _camera_feed(self) -> dict:
        """The worker's camera subscriptions: this node's topic names, namespace and remaps
        applied, and a node of its own beside this one."""
        if not self._worker_cameras:
            return {}
        return {"camera_topics": {k: self.resolve_topic_name(t) for k, t in topics.CAMERAS.items()},
                "camera_node": (f"{self.get_name()}_cameras", self.get_namespace())}

    def _bad_input(self, source: str, code: str, detail: str, now: float) -> None:
        self._inputs.bad_input(source, code, detail, now)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _stamp(self, header, now: float) -> float:
        return now if self.cfg.time_base == "receive" else stamp_to_sec(header.stamp)

    # ------------------------------------------------------------------ for the task action
    @property
    def commanding(self) -> bool:
        """Active (lifecycle) and configured: instructions are carried out."""
        return self._active and self.ctl is not None

    def now(self) -> float:
        return self._now()

    @staticmethod
    def steady() -> float:
        return time.monotonic()

    def status_snapshot(self) -> StatusSnapshot | None:
        with self._lock:
            return None if self.ctl is None else self.ctl.status(self._now())

    def start_goal_instruction(self, text: str) -> str:
        """Start an episode for an action goal: '' once started, else why it was not."""
        payload, error, code = goal_payload(text, self.cfg.max_instruction_bytes)
        if error:
            if code:
                self._bad_input("execute_instruction", code, error, self._now())
            return error
        with self._lock:
            if self.ctl is None or not self._active:
                return (f"the node is not active (lifecycle state "
                        f"{self._state_machine.current_state[1]})")
            what = self.ctl.on_instruction(payload, self._now())
        self.get_logger().info(f"instruction (action goal) {what}")
        return ""

    def pause_goal_instruction(self) -> None:
        """A cancelled or timed-out goal: pause, so the robot holds where it is."""
        with self._lock:
            if self.ctl is not None:
                self.ctl.on_instruction(b"", self._now())

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Apply live parameters atomically (all or none, between two ticks); refuse the rest
        with a reason. rclpy itself refuses read-only ones and type changes before this."""
        try:
            new, changes = live_config(self.cfg, params)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        with self._lock:
            self.cfg = new
            if self.ctl is not None:
                self.ctl.apply_config(new)
        self.get_logger().info("parameters set: " + ", ".join(f"{k}={v!r}" for k, v in changes.items()))
        return SetParametersResult(successful=True)

    def _on_reset_faults(self, _request, response):
        with self._lock:
            cleared = [] if self.ctl is None else self.ctl.reset_faults(self._now())
        response.success = True
        response.message = f"cleared: {', '.join(cleared)}" if cleared else "no latched model fault"
        self.get_logger().info(f"reset_faults: {response.message}")
        return response

    def _on_estop(self, msg: Bool) -> None:
        now = self._now()
        with self._lock:
            if self.ctl is None:  # not configured
                return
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
            self._bad_input("action_chunk", "bad_chunk", str(e), now)
            return
        with self._lock:
            if self.ctl is None:  # not configured
                return
            self.ctl.on_chunk(Chunk(
                chunk_id=data.chunk_id, episode_id=data.episode_id, stamp=data.stamp,
                step_dt=data.step_dt, actions=np.asarray(data.actions), reference_q=ref,
                prefix_length=data.prefix_length, source=data.source,
                inference_latency=data.inference_latency,
                # The message carries one stamp, the observation's: end to end starts there.
                image_stamp=data.stamp, layout_version=data.layout_version), now)

    # ------------------------------------------------------------------ outputs
    def _on_control(self) -> None:
        now = self._now()
        with self._lock:
            if self.ctl is None:  # not configured
                return
            cmd = self.ctl.tick(now)
            chunks = self.ctl.take_published()
        if cmd is not None:
            self._publish_command(cmd)
        if chunks:
            self._chunk_queue.extend(chunks)
            self._chunk_gc.trigger()

    def _publish_chunks(self) -> None:
        while self._chunk_queue:
            self._chunk_pub.publish(chunk_message(self._chunk_queue.popleft(), self._names,
                                                  self._layout))

    def _start_control_thread(self) -> None:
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
        if self.cfg.dry_run or self._traj_pub is None or not self._active:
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
        if self.cfg.cmd_vel_stamped:
            stamped = TwistStamped(twist=tw)
            stamped.header.stamp = traj.header.stamp
            stamped.header.frame_id = BASE_FRAME
            self._twist_pub.publish(stamped)
        else:
            self._twist_pub.publish(tw)

    def _on_status(self) -> None:
        now = self._now()
        with self._lock:
            if self.ctl is None:  # not configured
                return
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
             f"SCHED_FIFO {ct.priority}" if ct.realtime else "normal priority",
             # deadlines the wall-clock control thread missed (overruns; not made up later)
             "control_deadline_misses": 0 if ct is None else ct.skipped,
             **control_thread_timing(ct)}))
        self._last_mode, self._last_faults = log_status_change(
            self.get_logger(), "", snap, (self._last_mode, self._last_faults))

    def hold_and_close(self) -> None:
        """Shutdown: leave the robot holding where it is (if it was being commanded), then
        stop the worker."""
        self._stop_ticking()
        self._hold()
        self._active = False
        if self._goals is not None:
            self._goals.destroy()
            self._goals = None
        self._close_worker()


def control_thread_timing(ct: ControlThread | None) -> dict:
    """Where a long control period comes from: wake-up lateness and tick time [s]."""
    if ct is None:
        return {}
    return {f"control_{name}_{label}": w.percentile(q)
            for name, w in (("wake_late", ct.wake_late), ("tick_time", ct.tick_time))
            for label, q in (("p50", 50), ("p99", 99), ("max", 100))}


def goal_payload(text: str, max_bytes: int) -> tuple[bytes, str, str]:
    """An action goal's instruction as /instruction would carry it: (payload, "", "") to run,
    else (payload, why, fault code): the code is "" for an empty instruction (nothing to do)
    and the InstructionError's for a bad one (too long, not UTF-8)."""
    from xr1_policy_node.runtime.instruction import InstructionError, validate_instruction

    payload = text.encode("utf-8")
    try:
        if not validate_instruction(payload, max_bytes):
            return payload, "empty instruction: nothing to do (publish '' on instruction to pause)", ""
    except InstructionError as e:
        return payload, str(e), e.code
    return payload, "", ""


def live_config(cfg: NodeConfig, params: list[Parameter]) -> tuple[NodeConfig, dict]:
    """(cfg with the live parameter changes, {name: value}); raises ValueError with the reason
    they are refused: only LIVE_PARAMETERS change while a node runs, each of its field's type,
    in range."""
    changes = {}
    for p in params:
        if p.name not in LIVE_PARAMETERS:
            raise ValueError(f"{p.name} cannot change while the node runs; "
                             f"live: {', '.join(LIVE_PARAMETERS)}")
        want = type(getattr(cfg, p.name))
        value = float(p.value) if want is float and isinstance(p.value, int) else p.value
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise ValueError(f"{p.name} must be {want.__name__}, got {type(p.value).__name__}")
        changes[p.name] = value
    try:
        return dataclasses.replace(cfg, **changes), changes  # NodeConfig checks ranges
    except TypeError as e:
        raise ValueError(str(e)) from e


def refuse_invalid_transitions(node: LifecycleNode) -> None:
    """rclpy (Jazzy) raises out of its change_state service on a transition the current
    state does not have (e.g. activate while unconfigured), which ends the executor's spin:
    answer such a request with success = false instead, as rclcpp does."""
    service = node._service_change_state
    inner = service.callback

    def guarded(request, response):
        try:
            return inner(request, response)
        except Exception as e:  # rclpy's RCLError "Transition is not registered"
            node.get_logger().warning(f"lifecycle transition {request.transition.id} refused "
                                      f"in state {node._state_machine.current_state[1]}: {e}")
            response.success = False
            return response

    service.callback = guarded


def subscribe_inputs(node: Node, prefix: str, inputs: ControllerInputs, on_estop, group,
                     estop_group, cameras: bool = True) -> None:
    """One robot's input topics (joint states, cameras, instruction, e-stop), each name
    `prefix` + the default (prefix "/robot1/" for a robot of the fleet role)."""
    node.create_subscription(JointState, prefix + topics.JOINT_STATES, inputs.joint_state,
                             qos.SENSOR_QOS, callback_group=group)
    if cameras:
        for key, topic in topics.CAMERAS.items():
            node.create_subscription(Image, prefix + topic, lambda m, k=key: inputs.image(k, m),
                                     qos.SENSOR_QOS, callback_group=group)
    # raw=True: invalid UTF-8 must reach our validator, not raise inside rclpy.
    node.create_subscription(String, prefix + topics.INSTRUCTION, inputs.instruction,
                             qos.INSTRUCTION_QOS, callback_group=group, raw=True)
    node.create_subscription(Bool, prefix + topics.ESTOP, on_estop, qos.ESTOP_QOS,
                             callback_group=estop_group)


class ControllerInputs:
    """The input callbacks of one Controller: convert the message (a bad one is that robot's
    fault), then hand it over under the lock. `get_ctl()` is None before configure: inputs are
    not read at all then."""

    def __init__(self, get_ctl, lock: threading.Lock, names: tuple[str, ...], now, stamp,
                 logger, label: str = "") -> None:
        self._ctl, self._lock, self._names = get_ctl, lock, names
        self._now, self._stamp, self._log = now, stamp, logger
        self._label = label  # log prefix ("robot1: " in the fleet role)

    def bad_input(self, source: str, code: str, detail: str, now: float) -> None:
        with self._lock:
            if (ctl := self._ctl()) is not None:
                ctl.on_bad_input(source, code, detail, now)

    def image(self, key: str, msg: Image) -> None:
        now = self._now()
        try:
            arr = np.array(image_to_numpy(msg, "rgb8"))  # copy: the message is reused
        except MessageError as e:
            self.bad_input(key, f"bad_image:{key}", str(e), now)
            return
        with self._lock:
            if (ctl := self._ctl()) is not None:
                ctl.on_image(key, arr, self._stamp(msg.header, now), now)

    def joint_state(self, msg: JointState) -> None:
        now = self._now()
        try:
            q = joint_state_to_numpy(msg, self._names).position
        except MessageError as e:
            self.bad_input("joint_states", "bad_joint_state", str(e), now)
            return
        with self._lock:
            if (ctl := self._ctl()) is not None:
                ctl.on_joint_state(q, self._stamp(msg.header, now), now)

    def instruction(self, raw: bytes) -> None:
        from xr1_policy_node.runtime.instruction import InstructionError, cdr_string_payload

        now = self._now()
        try:
            payload = cdr_string_payload(raw)
        except InstructionError as e:
            self.bad_input("instruction", e.code, str(e), now)
            self._log.warning(f"{self._label}instruction rejected: {e}")
            return
        with self._lock:
            if (ctl := self._ctl()) is None:
                return
            what = ctl.on_instruction(payload, now)
        self._log.info(f"{self._label}instruction {what}")


def chunk_message(ch: Chunk, names: tuple[str, ...], layout: str) -> ActionChunk:
    """A Chunk as /xr1/action_chunk."""
    return chunk_to_msg(ActionChunkData(
        actions=ch.actions, stamp=ch.stamp, chunk_id=ch.chunk_id, episode_id=ch.episode_id,
        step_dt=ch.step_dt, layout_version=layout,
        reference=JointArrays(names, ch.reference_q, stamp=ch.stamp),
        prefix_length=ch.prefix_length, source=ch.source,
        inference_latency=ch.inference_latency))


def log_status_change(logger, label: str, snap: StatusSnapshot, last: tuple) -> tuple:
    """Log mode and faults when they differ from `last` (mode, faults); returns the new."""
    if (snap.mode, snap.faults) != last:
        text = (f"{label}mode={snap.mode.name} episode={snap.episode_id} "
                f"faults={list(snap.faults)} "
                + " ".join(f"[{k}: {snap.fault_details[k]}]" for k in snap.faults
                           if k in snap.fault_details))
        # rclpy pins a severity per call site: one call per severity.
        if snap.faults:
            logger.warning(text)
        else:
            logger.info(text)
    return snap.mode, snap.faults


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
    stages = list(s.latency_stages)
    m.latency_stages = stages
    m.latency_stages_p50 = [float(s.latency_stages[k][0]) for k in stages]
    m.latency_stages_p99 = [float(s.latency_stages[k][1]) for k in stages]
    return m


def diagnostics_msg(s: StatusSnapshot, name: str, stamp, extra: dict | None = None,
                    kind: str = "executor") -> DiagnosticArray:
    st = DiagnosticStatus()
    st.name = f"{name}: {kind}"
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
    for stage, (p50, p99) in s.latency_stages.items():
        values[f"latency.{stage}_p50"], values[f"latency.{stage}_p99"] = p50, p99
    values.update(s.counters)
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

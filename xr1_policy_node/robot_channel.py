"""RobotChannel: one robot's ROS side, composed by the single node (node.py, the topics without
a prefix) and by the fleet node (fleet_node.py, one channel per robot under `/R/`).

A channel owns its robot's topics (inputs, /xr1/action_chunk in or out, /xr1/status), its
execute_instruction action (it is the action's GoalHost), its e-stop and its reset_faults
service, and the robot's Controller from configure (`attach`) to cleanup (`detach`). Messages
are converted by xr1_msgs_py; a bad one is this robot's fault. The node decides when the
channel publishes (its ticks and timers) and what "active" means.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool, String
from std_srvs.srv import Trigger
from xr1_msgs.msg import ActionChunk, PolicyStatus

from xr1_msgs_py import qos, topics
from xr1_msgs_py.chunk import chunk_fields_to_msg, msg_to_chunk_fields
from xr1_msgs_py.errors import MessageError
from xr1_msgs_py.image import image_to_numpy
from xr1_msgs_py.joint_state import joint_state_to_numpy
from xr1_msgs_py.status import status_msg
from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.controller import Command, Controller
from xr1_policy_node.runtime.modes import StatusSnapshot
from xr1_policy_node.task_action import ACTION_NAME, InstructionActionServer


class RobotChannel:
    """`node`: the rclpy node the topics belong to; it provides `lock`, `joint_names`,
    `now()`, `stamp(header, now)` and `cfg` (ServingNode does). `name`: "" (the node's own
    topics) or the robot R of a fleet (topics under /R/, log lines "R: ..."). What the robot's role needs: `chunks_in` (the
    executor: /xr1/action_chunk is read, solved and run), else chunks go out; `goals` (the
    action; not the executor of a split pair, which only runs chunks); `cameras` (not when the
    worker subscribes to them itself). `active()`: the node commands now; `why_inactive()`: a
    goal's rejection when not; `on_command`: publishes a command at once (the e-stop's hold).
    `groups`: callback groups of the inputs and of the e-stop."""

    def __init__(self, node: Node, name: str = "", *, chunks_in: bool = False,
                 goals: bool = True, cameras: bool = True,
                 active: Callable[[], bool], why_inactive: Callable[[], str],
                 on_command: Callable[[Command], None] | None = None, groups=(None, None)) -> None:
        self.ctl: Controller | None = None
        self.name = name
        self.label = f"{name}: " if name else ""
        label, prefix = self.label, f"/{name}/" if name else ""
        self._node, self._lock = node, node.lock
        self._active, self._why_inactive, self._on_command = active, why_inactive, on_command
        inputs, estop = groups
        self.inputs = ControllerInputs(lambda: self.ctl, node.lock, node.joint_names, node.now,
                                       node.stamp, node.get_logger(), label=label)
        sub = node.create_subscription
        sub(JointState, prefix + topics.JOINT_STATES, self.inputs.joint_state, qos.SENSOR_QOS,
            callback_group=inputs)
        if cameras:
            for key, topic in topics.CAMERAS.items():
                sub(Image, prefix + topic, lambda m, k=key: self.inputs.image(k, m),
                    qos.SENSOR_QOS, callback_group=inputs)
        # raw=True: invalid UTF-8 must reach our validator, not raise inside rclpy.
        sub(String, prefix + topics.INSTRUCTION, self.inputs.instruction, qos.INSTRUCTION_QOS,
            callback_group=inputs, raw=True)
        sub(Bool, prefix + topics.ESTOP, self._on_estop, qos.ESTOP_QOS, callback_group=estop)
        self.chunk_pub = None
        if chunks_in:
            sub(ActionChunk, prefix + topics.ACTION_CHUNK, self._on_chunk, qos.CHUNK_QOS,
                callback_group=inputs)
        else:
            self.chunk_pub = node.create_publisher(ActionChunk, prefix + topics.ACTION_CHUNK,
                                                   qos.CHUNK_QOS)
        self.status_pub = node.create_publisher(PolicyStatus, prefix + topics.STATUS,
                                                qos.STATUS_QOS)
        # An operator's "I have looked": clears latched model faults, inference is retried.
        node.create_service(Trigger, f"~/{name}/reset_faults" if name else "~/reset_faults",
                            self._on_reset_faults)
        self._last: tuple = (None, ())  # mode and faults last logged
        self.goals = None
        if goals:  # a goal is an episode of this robot (task_action.py)
            success = node.cfg.success_topic
            if prefix and success:  # the robot's own detector: /R/sim/success in the sim
                success = prefix + success.lstrip("/")
            self.goals = InstructionActionServer(node, success, host=self,
                                                 action_name=prefix + ACTION_NAME)

    # ------------------------------------------------------------------ lifecycle hooks
    def attach(self, ctl: Controller) -> None:
        """configure: the robot's controller (call under the node's lock)."""
        self.ctl = ctl

    def detach(self) -> Controller | None:
        """cleanup: the controller is gone from here on; returns it (call under the lock)."""
        ctl, self.ctl = self.ctl, None
        return ctl

    def hold(self, latch: bool = True) -> None:
        """Publish one hold command where the robot is (the e-stop path); `latch=False` undoes
        the latch afterwards unless an e-stop was already engaged, so activate resumes."""
        with self._lock:
            if (ctl := self.ctl) is None:
                return
            engaged = ctl.estop
            cmd = ctl.on_estop(True, self.now()) if ctl.motion.seeded else None
            if not latch and not engaged:
                ctl.on_estop(False, self.now())
        if cmd is not None and self._on_command is not None:
            self._on_command(cmd)

    def close_goals(self) -> None:
        """Shutdown: a running goal is aborted, the action server goes."""
        if self.goals is not None:
            self.goals.destroy()
            self.goals = None

    # ------------------------------------------------------------------ outputs
    def publish_chunks(self, chunks: list[Chunk]) -> None:
        for ch in chunks:
            self.chunk_pub.publish(chunk_fields_to_msg(ch, self._node.joint_names))

    def publish_status(self, snap: StatusSnapshot, stamp) -> None:
        """/xr1/status; mode and fault changes go to the log."""
        self.status_pub.publish(status_msg(snap, stamp))
        self._last = log_status_change(self.get_logger(), self.label, snap, self._last)

    # ------------------------------------------------------------------ the action's host
    @property
    def commanding(self) -> bool:
        """Active (lifecycle) and configured: this robot's instructions are carried out."""
        return self._active() and self.ctl is not None

    def now(self) -> float:
        return self._node.now()

    @staticmethod
    def steady() -> float:
        return time.monotonic()

    def get_logger(self):
        return self._node.get_logger()

    def status_snapshot(self) -> StatusSnapshot | None:
        with self._lock:
            return None if self.ctl is None else self.ctl.status(self.now())

    def start_goal_instruction(self, text: str) -> str:
        """Start an episode for an action goal: '' once started, else why it was not."""
        payload, error, code = goal_payload(text, self._node.cfg.max_instruction_bytes)
        if error:
            if code:  # a malformed goal is this robot's bad input
                self.inputs.bad_input("execute_instruction", code, error, self.now())
            return error
        with self._lock:
            if not self.commanding:
                return self._why_inactive()
            what = self.ctl.on_instruction(payload, self.now())
        self.get_logger().info(f"{self.label}instruction (action goal) {what}")
        return ""

    def pause_goal_instruction(self) -> None:
        """A cancelled or timed-out goal: pause, so the robot holds where it is."""
        with self._lock:
            if self.ctl is not None:
                self.ctl.on_instruction(b"", self.now())

    # ------------------------------------------------------------------ callbacks
    def _on_estop(self, msg: Bool) -> None:
        now = self.now()
        with self._lock:
            if self.ctl is None:  # not configured
                return
            was = self.ctl.estop
            cmd = self.ctl.on_estop(bool(msg.data), now)  # the inference role: no command
        if cmd is not None and self._on_command is not None:
            self._on_command(cmd)  # at once, not at the next tick
        if was != bool(msg.data):
            self.get_logger().warning(
                f"{self.label}E-STOP latched" if msg.data else f"{self.label}e-stop released")

    def _on_reset_faults(self, _request, response):
        with self._lock:
            cleared = [] if self.ctl is None else self.ctl.reset_faults(self.now())
        response.success = True
        response.message = f"cleared: {', '.join(cleared)}" if cleared else "no latched model fault"
        self.get_logger().info(f"{self.label}reset_faults: {response.message}")
        return response

    def _on_chunk(self, msg: ActionChunk) -> None:
        now = self.now()
        try:
            chunk = msg_to_chunk_fields(msg, self._node.joint_names, Chunk)
        except MessageError as e:
            self.inputs.bad_input("action_chunk", "bad_chunk", str(e), now)
            return
        with self._lock:
            if self.ctl is not None:  # else not configured
                self.ctl.on_chunk(chunk, now)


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

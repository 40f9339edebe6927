"""The fleet role: one inference node serving N robot namespaces, their requests batched.

    python -m xr1_policy_node --role fleet --set "robots=[robot1, robot2]" --checkpoint DIR

Per robot `R` (config ``robots``) it reads the topics a robot's inference node reads, under
`/R/` (`/R/joint_states`, `/R/camera/*/image_raw`, `/R/instruction`, `/R/xr1/estop`) and
publishes `/R/xr1/action_chunk` and `/R/xr1/status` (and one entry per robot in
/diagnostics); each robot runs today's executor role on board (`--role executor --ros-args -r
__ns:=/R`). Per robot one ``Controller`` in the inference role (its own observation buffer,
faults, episode, prefix and latency estimate), all ticked by one timer at the control rate;
their requests share one worker process through ``runtime.batch_worker.BatchFront`` (window
``batch_window_s``). A robot's bad input or model fault is its own; only a dead or hung
worker is everyone's. Each robot has its `/R/execute_instruction` action (success from
`/R/sim/success`, or its own task detector); live parameters apply to every robot.
"""

from __future__ import annotations

import dataclasses
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.lifecycle import Node as LifecycleNode
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from xr1_msgs.msg import ActionChunk, PolicyStatus

from xr1_msgs_py import qos, topics
from xr1_msgs_py.params import declare_params
from xr1_msgs_py.stamps import stamp_to_sec
from xr1_policy_node.node import (
    LIVE_PARAMETERS,
    NODE_NAME,
    ControllerInputs,
    chunk_message,
    diagnostics_msg,
    goal_payload,
    live_config,
    log_status_change,
    make_supervisor,
    refuse_invalid_transitions,
    status_msg,
    subscribe_inputs,
)
from xr1_policy_node.paths import resolve_path
from xr1_policy_node.runtime.batch_worker import BatchFront
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.controller import Controller
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.task_action import ACTION_NAME, InstructionActionServer


class RobotChannel:
    """One robot of the fleet: its topics, its Controller (from configure to cleanup)."""

    def __init__(self, node: FleetNode, name: str) -> None:
        self.name = name
        self.ctl: Controller | None = None
        self._node = node
        prefix = f"/{name}/"
        self.inputs = ControllerInputs(lambda: self.ctl, node.lock, node.joint_names, node.now,
                                       node.stamp, node.get_logger(), label=f"{name}: ")
        subscribe_inputs(node, prefix, self.inputs, self._on_estop, None, None)
        self.chunk_pub = node.create_publisher(ActionChunk, prefix + topics.ACTION_CHUNK,
                                               qos.CHUNK_QOS)
        self.status_pub = node.create_publisher(PolicyStatus, prefix + topics.STATUS,
                                                qos.STATUS_QOS)
        node.create_service(Trigger, f"~/{name}/reset_faults", self._on_reset_faults)
        self.last = (None, ())  # mode and faults last logged
        # /R/execute_instruction: a goal is an episode of this robot (task_action.py); success
        # from its task detector, /R/sim/success in the sim.
        success = prefix + node.cfg.success_topic.lstrip("/") if node.cfg.success_topic else ""
        self.goals = InstructionActionServer(node, success, host=self,
                                             action_name=prefix + ACTION_NAME)

    # ------------------------------------------------------------------ the action's host
    @property
    def commanding(self) -> bool:
        """Active (lifecycle) and configured: this robot's instructions are carried out."""
        return self._node.ticking and self.ctl is not None

    def now(self) -> float:
        return self._node.now()

    @staticmethod
    def steady() -> float:
        return time.monotonic()

    def get_logger(self):
        return self._node.get_logger()

    def status_snapshot(self):
        with self._node.lock:
            return None if self.ctl is None else self.ctl.status(self._node.now())

    def start_goal_instruction(self, text: str) -> str:
        """Start this robot's episode for an action goal: '' once started, else why not."""
        payload, error, code = goal_payload(text, self._node.cfg.max_instruction_bytes)
        if error:
            if code:  # a malformed goal is this robot's bad input, as PolicyNode records it
                with self._node.lock:
                    if self.ctl is not None:
                        self.ctl.on_bad_input("execute_instruction", code, error,
                                              self._node.now())
            return error
        with self._node.lock:
            if not self.commanding:
                return "the fleet node is not active"
            what = self.ctl.on_instruction(payload, self._node.now())
        self.get_logger().info(f"{self.name}: instruction (action goal) {what}")
        return ""

    def pause_goal_instruction(self) -> None:
        with self._node.lock:
            if self.ctl is not None:
                self.ctl.on_instruction(b"", self._node.now())

    def _on_estop(self, msg: Bool) -> None:
        with self._node.lock:
            if self.ctl is None:
                return
            was = self.ctl.estop
            self.ctl.on_estop(bool(msg.data), self._node.now())  # the inference role: no command
        if was != bool(msg.data):
            self._node.get_logger().warning(
                f"{self.name}: E-STOP latched" if msg.data else f"{self.name}: e-stop released")

    def _on_reset_faults(self, _request, response):
        with self._node.lock:
            cleared = [] if self.ctl is None else self.ctl.reset_faults(self._node.now())
        response.success = True
        response.message = f"cleared: {', '.join(cleared)}" if cleared else "no latched model fault"
        self._node.get_logger().info(f"{self.name}: reset_faults: {response.message}")
        return response


class FleetNode(LifecycleNode):
    """A managed node like PolicyNode: configure starts the worker and the robots'
    controllers, activate starts the tick, deactivate stops it, cleanup stops the worker."""

    def __init__(self, cfg: NodeConfig, node_name: str = NODE_NAME, context=None) -> None:
        super().__init__(node_name, context=context)
        from xr1_policy_node.kinematics import RobotDescription

        self.cfg = cfg = declare_params(self, cfg, live=LIVE_PARAMETERS)
        if cfg.role != "fleet":
            raise ValueError(f"FleetNode serves the fleet role, not {cfg.role!r}")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        refuse_invalid_transitions(self)
        self._desc_path = resolve_path(cfg.robot_description)
        self._desc = RobotDescription.load(self._desc_path)
        self.joint_names = tuple(self._desc.joint_order)
        self._layout = str(self._desc.action_layout.version)
        self.lock = threading.Lock()
        self.front: BatchFront | None = None  # from configure to cleanup
        self.robots = [RobotChannel(self, name) for name in cfg.robots]
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos.DIAGNOSTICS_QOS)
        self._timer = None
        self.create_timer(1.0 / cfg.status_rate_hz, self._on_status,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"role=fleet robots={list(cfg.robots)} worker={cfg.worker} "
            f"window={1e3 * cfg.batch_window_s:g} ms max_batch={cfg.batch_max_size or 'all'} "
            f"control={cfg.control_rate_hz:g} Hz "
            f"policy={cfg.scripted_policy or cfg.checkpoint or '-'}")

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg = self.cfg
        per_robot = self._robot_config()
        with self.lock:
            self.front = BatchFront(make_supervisor(per_robot, self._desc_path,
                                                    slots=len(self.robots)),
                                    cfg.batch_window_s, cfg.control_dt, cfg.batch_max_size)
            for r in self.robots:
                r.ctl = Controller(per_robot, MotionStage(self._desc, cfg.control_dt),
                                   self.front.port(r.name), layout_version=self._layout)
        self.get_logger().info(f"configured: worker starting for {len(self.robots)} robots")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._timer = self.create_timer(self.cfg.control_dt, self._on_control)
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_ticking()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.hold_and_close()
        return TransitionCallbackReturn.SUCCESS

    def hold_and_close(self) -> None:
        """Shutdown: stop ticking and the worker (the fleet commands no robot: each executor
        holds when its chunks run out)."""
        self._stop_ticking()
        self._close()

    @property
    def ticking(self) -> bool:
        """Active: the control timer runs."""
        return self._timer is not None

    def _stop_ticking(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def _close(self) -> None:
        with self.lock:
            front, self.front = self.front, None
            for r in self.robots:
                r.ctl = None
        if front is not None:
            front.close()

    def _on_set_parameters(self, params) -> SetParametersResult:
        """The live parameters, as PolicyNode takes them, for every robot at once."""
        try:
            new, changes = live_config(self.cfg, params)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        with self.lock:
            self.cfg = new
            for r in self.robots:
                if r.ctl is not None:
                    r.ctl.apply_config(self._robot_config())
        self.get_logger().info("parameters set: " + ", ".join(f"{k}={v!r}" for k, v in changes.items()))
        return SetParametersResult(successful=True)

    def _robot_config(self) -> NodeConfig:
        """Each robot's controller is the inference role's (no IK, no motion): the executor on
        the robot solves and drives."""
        return dataclasses.replace(self.cfg, role="inference", robots=())

    # ------------------------------------------------------------------ clock
    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def stamp(self, header, now: float) -> float:
        return now if self.cfg.time_base == "receive" else stamp_to_sec(header.stamp)

    # ------------------------------------------------------------------ ticks
    def _on_control(self) -> None:
        now = self.now()
        out = []
        with self.lock:
            if self.front is None:
                return
            self.front.collect()  # results first: a robot with its chunk may ask again now
            for r in self.robots:
                r.ctl.tick(now)
                out.append((r, r.ctl.take_published()))
            self.front.send_due()
        for r, chunks in out:
            for ch in chunks:
                r.chunk_pub.publish(chunk_message(ch, self.joint_names, self._layout))

    def _on_status(self) -> None:
        now = self.now()
        with self.lock:
            if self.front is None:
                return
            snaps = [(r, r.ctl.status(now)) for r in self.robots]
            f = self.front
            batching = {"batches": f.batches, "batch_max_wait_ms": 1e3 * f.max_wait,
                        "batch_sizes": " ".join(f"{k}:{v}" for k, v in sorted(f.sizes.items()))}
        stamp = self.get_clock().now().to_msg()
        diag = DiagnosticArray()
        diag.header.stamp = stamp
        for r, snap in snaps:
            r.status_pub.publish(status_msg(snap, stamp))
            diag.status += diagnostics_msg(snap, f"{self.get_name()}/{r.name}", stamp,
                                           batching, kind="fleet inference").status
            r.last = log_status_change(self.get_logger(), f"{r.name}: ", snap, r.last)
        self._diag_pub.publish(diag)

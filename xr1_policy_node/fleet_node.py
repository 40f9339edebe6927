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

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn

from xr1_msgs_py import qos, topics
from xr1_msgs_py.diagnostics import diagnostics_array, diagnostics_status
from xr1_policy_node.node_base import NODE_NAME, ServingNode, make_supervisor
from xr1_policy_node.robot_channel import RobotChannel
from xr1_policy_node.runtime.batch_worker import BatchFront
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.controller import Controller
from xr1_policy_node.runtime.motion import MotionStage


class FleetNode(ServingNode):
    """A managed node like PolicyNode: configure starts the worker and the robots'
    controllers, activate starts the tick, deactivate stops it, cleanup stops the worker."""

    def __init__(self, cfg: NodeConfig, node_name: str = NODE_NAME, context=None) -> None:
        super().__init__(cfg, node_name, context=context)
        cfg = self.cfg
        self.front: BatchFront | None = None  # from configure to cleanup
        self._timer = None
        # Each robot: today's inference role under /R/ (the executor on board drives it).
        self.robots = [RobotChannel(self, name, active=lambda: self.ticking,
                                    why_inactive=lambda: "the fleet node is not active")
                       for name in cfg.robots]
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos.DIAGNOSTICS_QOS)
        self.create_timer(1.0 / cfg.status_rate_hz, self._on_status,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"role=fleet robots={list(cfg.robots)} worker={cfg.worker} "
            f"window={1e3 * cfg.batch_window_s:g} ms max_batch={cfg.batch_max_size or 'all'} "
            f"control={cfg.control_rate_hz:g} Hz "
            f"policy={cfg.scripted_policy or cfg.checkpoint or '-'}")

    def _check_role(self, role: str) -> None:
        if role != "fleet":
            raise ValueError(f"FleetNode serves the fleet role, not {role!r}")

    def _apply_config(self, cfg: NodeConfig) -> None:
        """The live parameters, as PolicyNode takes them, for every robot at once."""
        for r in self.robots:
            if r.ctl is not None:
                r.ctl.apply_config(self._robot_config())

    def _robot_config(self) -> NodeConfig:
        """Each robot's controller is the inference role's (no IK, no motion): the executor on
        the robot solves and drives."""
        return dataclasses.replace(self.cfg, role="inference", robots=())

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg = self.cfg
        per_robot = self._robot_config()
        with self.lock:
            self.front = BatchFront(make_supervisor(per_robot, self.desc_path,
                                                    slots=len(self.robots)),
                                    cfg.batch_window_s, cfg.control_dt, cfg.batch_max_size)
            for r in self.robots:
                r.attach(Controller(per_robot, MotionStage(self.desc, cfg.control_dt),
                                    self.front.port(r.name), layout_version=self.layout))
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
                r.detach()
        if front is not None:
            front.close()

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
            r.publish_chunks(chunks)

    def _on_status(self) -> None:
        now = self.now()
        with self.lock:
            if self.front is None:
                return
            snaps = [(r, r.ctl.status(now)) for r in self.robots]
            f = self.front
            info = f.supervisor.policy_info()
            batching = {"batches": f.batches, "batch_max_wait_ms": 1e3 * f.max_wait,
                        "batch_sizes": " ".join(f"{k}:{v}" for k, v in sorted(f.sizes.items()))}
        self.check_action_rate(info)
        stamp = self.get_clock().now().to_msg()
        for r, snap in snaps:
            r.publish_status(snap, stamp)
        self._diag_pub.publish(diagnostics_array(
            [diagnostics_status(snap, f"{self.get_name()}/{r.name}", batching,
                                kind="fleet inference") for r, snap in snaps], stamp))

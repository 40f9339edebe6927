"""ROS 2 wiring of the xr1 policy node: one robot's channel, the control tick and the status
around runtime.Controller.

Roles (config ``role``): "combined" (inference + execution in one node), "inference" (publishes
/xr1/action_chunk only), "executor" (consumes /xr1/action_chunk, drives the robot). Same code;
split deployment is just two nodes on the DDS network. The robot's topics, action, e-stop and
reset are robot_channel.RobotChannel; parameters and the worker are node_base's; messages are
converted in xr1_msgs_py.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from trajectory_msgs.msg import JointTrajectory

from xr1_msgs_py import qos, topics
from xr1_msgs_py.command import trajectory_msg, twist_msg
from xr1_msgs_py.diagnostics import diagnostics_msg
from xr1_policy_node.node_base import LIVE_PARAMETERS, NODE_NAME, ServingNode, make_supervisor
from xr1_policy_node.plan_publisher import PlanPublisher
from xr1_policy_node.robot_channel import RobotChannel
from xr1_policy_node.runtime.config import NodeConfig, resolve_auto
from xr1_policy_node.runtime.control_thread import ControlThread
from xr1_policy_node.runtime.controller import Command, Controller
from xr1_policy_node.runtime.modes import Mode
from xr1_policy_node.runtime.motion import MotionStage

__all__ = ["LIVE_PARAMETERS", "NODE_NAME", "PolicyNode"]
CLOCK_STALL_S = 1.0  # wall seconds without the node clock moving = a stalled /clock


class PolicyNode(ServingNode):
    """A managed node: configure loads the checkpoint and starts the worker; activate starts
    the control tick, so commands flow; deactivate publishes one hold command and stops the
    tick; cleanup stops the worker. `autostart` (the default) runs configure + activate at
    start-up, so `python -m xr1_policy_node` still serves in one step."""

    def __init__(self, cfg: NodeConfig, node_name: str = NODE_NAME) -> None:
        super().__init__(cfg, node_name)
        cfg, desc = self.cfg, self.desc
        self._pos_names = list(desc.position_joints)
        self._pidx = desc.indices(desc.position_joints)
        lim = desc.limits.select(self._pos_names)
        self._pos_limits = (np.asarray(lim.lower), np.asarray(lim.upper))
        self._control_group = MutuallyExclusiveCallbackGroup()  # the 100 Hz timer (and e-stop)
        status = MutuallyExclusiveCallbackGroup()
        executor = cfg.role == "executor"
        # Images go to the process worker directly (cameras_in_worker), or through this node;
        # "auto" decides by the CPUs this process may use (runtime/config.resolve_auto).
        cams, _, why = resolve_auto(cfg)
        if why:
            self.get_logger().info(why)
        self._worker_cameras = not executor and cfg.worker == "process" and cams
        self._active = False  # commands are published only while active
        self.robot = RobotChannel(
            self, chunks_in=executor, goals=not executor,
            cameras=not executor and not self._worker_cameras,
            active=lambda: self._active, why_inactive=self._why_inactive,
            on_command=self._publish_command,
            groups=(MutuallyExclusiveCallbackGroup(), self._control_group))
        self._traj_pub = self._twist_pub = None
        if cfg.role != "inference":  # the inference role commands nothing
            self._traj_pub = self.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY,
                                                   qos.COMMAND_QOS)
            self._twist_pub = self.create_publisher(TwistStamped if cfg.cmd_vel_stamped else Twist,
                                                    topics.CMD_VEL, qos.COMMAND_QOS)
        if not executor:
            # Chunks leave on the callback thread, not the control thread: the tick queues
            # them and triggers this guard condition (message conversion off the 100 Hz path).
            self._chunk_queue: deque = deque()
            self._chunk_gc = self.create_guard_condition(
                lambda: self.robot.publish_chunks(self._drain()), callback_group=status)
        # Plans and executed paths for RViz / Foxglove, sent by a process of their own.
        self._plans = (PlanPublisher(self, self.desc_path, cfg.plan_frame_id)
                       if cfg.publish_plans and cfg.role != "inference" else None)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos.DIAGNOSTICS_QOS)
        self._control_thread: ControlThread | None = None
        self._control_timer = None
        # Status on the steady clock: it keeps reporting when /clock stops (sim gone).
        self.create_timer(1.0 / cfg.status_rate_hz, self._on_status, callback_group=status,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._clock_seen = (self.now(), time.monotonic())
        self.get_logger().info(
            f"role={cfg.role} worker={cfg.worker} dry_run={cfg.dry_run} "
            f"control={cfg.control_rate_hz:g} Hz chunk={cfg.chunk_rate_hz:g} Hz "
            f"k={cfg.trigger_remaining} prefix<={cfg.max_prefix_steps} "
            f"policy={cfg.scripted_policy or cfg.checkpoint or '-'}")

    @property
    def ctl(self) -> Controller | None:
        """The robot's controller, from configure to cleanup."""
        return self.robot.ctl

    def _check_role(self, role: str) -> None:
        if role == "fleet":  # set by a ROS parameter: the fleet is a node of its own
            raise ValueError("role fleet: give it to --role or in the --config file")

    def _apply_config(self, cfg: NodeConfig) -> None:
        if self.ctl is not None:
            self.ctl.apply_config(cfg)

    def _why_inactive(self) -> str:
        return f"the node is not active (lifecycle state {self._state_machine.current_state[1]})"

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg = self.cfg
        with self.lock:
            self.robot.attach(Controller(
                cfg, MotionStage(self.desc, cfg.control_dt),
                make_supervisor(cfg, self.desc_path, **self._camera_feed()),
                layout_version=self.layout))
        self.get_logger().info("configured: worker starting "
                               f"({cfg.scripted_policy or cfg.checkpoint or 'executor'})")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg = self.cfg
        if cfg.use_sim_time:
            self._control_timer = self.create_timer(cfg.control_dt, self._on_control,
                                                    callback_group=self._control_group)
        else:  # wall clock: a thread of its own, so executor load does not delay the tick
            ct = self._control_thread = ControlThread(
                cfg.control_dt, self._on_control, self._on_control_error,
                cfg.control_priority, window=cfg.latency_window)
            ct.start()
            if ct.priority_error:
                self.get_logger().warning(f"control thread at normal priority: {ct.priority_error}")
            elif ct.realtime:
                self.get_logger().info(f"control thread SCHED_FIFO {ct.priority}")
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_ticking()
        self.robot.hold(latch=False)
        self._active = False
        self.get_logger().info("deactivated: robot left holding, no more commands")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_worker()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.hold_and_close()
        return TransitionCallbackReturn.SUCCESS

    def hold_and_close(self) -> None:
        """Shutdown: leave the robot holding where it is (if it was being commanded), then
        stop the worker."""
        self._stop_ticking()
        self.robot.hold()
        self._active = False
        self.robot.close_goals()
        self._close_worker()
        if self._plans is not None:
            self._plans.close()

    def _stop_ticking(self) -> None:
        if self._control_thread is not None:
            self._control_thread.stop()  # no tick may follow the hold command
            self._control_thread = None
        if self._control_timer is not None:
            self.destroy_timer(self._control_timer)
            self._control_timer = None

    def _close_worker(self) -> None:
        with self.lock:
            ctl = self.robot.detach()
        if ctl is not None:
            ctl.supervisor.close()

    def _camera_feed(self) -> dict:
        """The worker's camera subscriptions: this node's topic names, namespace and remaps
        applied, and a node of its own beside this one."""
        if not self._worker_cameras:
            return {}
        return {"camera_topics": {k: self.resolve_topic_name(t) for k, t in topics.CAMERAS.items()},
                "camera_node": (f"{self.get_name()}_cameras", self.get_namespace())}

    # ------------------------------------------------------------------ outputs
    def _on_control(self) -> None:
        now = self.now()
        with self.lock:
            if self.ctl is None:  # not configured
                return
            cmd = self.ctl.tick(now)
            chunks = self.ctl.take_published()
            if self._plans is not None:
                self._plans.watch(self.ctl, now)  # queues a reference: never blocks
        if cmd is not None:
            self._publish_command(cmd)
        if chunks:
            self._chunk_queue.extend(chunks)
            self._chunk_gc.trigger()

    def _drain(self) -> list:
        out = []
        while self._chunk_queue:
            out.append(self._chunk_queue.popleft())
        return out

    def _on_control_error(self, e: BaseException) -> None:
        self.get_logger().error(f"control tick failed: {type(e).__name__}: {e}")

    def _publish_command(self, cmd: Command) -> None:
        if self.cfg.dry_run or self._traj_pub is None or not self._active:
            return
        # Node and robot share a clock (time_base "stamp": sim time, or synced): the command
        # is stamped with the tick it was computed at (JTC: start time); else 0 = "start now".
        traj = trajectory_msg(self._pos_names, cmd.positions[self._pidx],
                              cmd.velocities[self._pidx], self.cfg.command_lead_s,
                              cmd.stamp if self.cfg.time_base == "stamp" else None,
                              self.cfg.command_brake_s, *self._pos_limits)
        self._traj_pub.publish(traj)
        self._twist_pub.publish(twist_msg(cmd.base_twist, self.cfg.cmd_vel_stamped, traj))

    def _on_status(self) -> None:
        now = self.now()
        with self.lock:
            if self.ctl is None:  # not configured
                return
            snap = self.ctl.status(now)
            info = self.ctl.supervisor.policy_info()
        self.check_action_rate(info)
        if now != self._clock_seen[0]:
            self._clock_seen = (now, time.monotonic())
        elif time.monotonic() - self._clock_seen[1] > CLOCK_STALL_S:
            # The node clock stopped (use_sim_time and no /clock): no tick runs, say so.
            snap = dataclasses.replace(snap, mode=Mode.HOLDING,
                                       faults=tuple(sorted({*snap.faults, "clock_stalled"})))
        stamp = self.get_clock().now().to_msg()
        self.robot.publish_status(snap, stamp)
        ct = self._control_thread
        self._diag_pub.publish(diagnostics_msg(
            snap, self.get_name(), self.get_clock().now().to_msg(),
            {"control_thread": "timer (sim time)" if ct is None else
             f"SCHED_FIFO {ct.priority}" if ct.realtime else "normal priority",
             # deadlines the wall-clock control thread missed (overruns; not made up later)
             "control_deadline_misses": 0 if ct is None else ct.skipped,
             **control_thread_timing(ct)}))


def control_thread_timing(ct: ControlThread | None) -> dict:
    """Where a long control period comes from: wake-up lateness and tick time [s]."""
    if ct is None:
        return {}
    return {f"control_{name}_{label}": w.percentile(q)
            for name, w in (("wake_late", ct.wake_late), ("tick_time", ct.tick_time))
            for label, q in (("p50", 50), ("p99", 99), ("max", 100))}

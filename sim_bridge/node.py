"""The ROS 2 wiring of the sim bridge: topics in and out around `SimCore`.

Threads: the callback thread (rclpy's executor: subscriptions), the physics loop (steps the sim, publishes /clock and
/joint_states, posts camera snapshots) and the render thread (draws and publishes images).
The sim is touched only under `self._lock`; images never hold it, so rendering cannot stall
physics. All stamps are sim time.

Topics besides the robot's (docs: sim_bridge/README.md):
  /sim/reset      std_msgs/String  in: "" or JSON {"seed": int, "target": "red"|"green"}
  /sim/task       std_msgs/String  out, latched: the episode as JSON (instruction, target, ...)
  /sim/success    std_msgs/Bool    out, latched: the detector's verdict, on every change
  /sim/milestones std_msgs/String  out, latched: reached/grasped/lifted/placed JSON, on change
  /sim/stats      std_msgs/String  out, 1 Hz: command counters, rejections, frame drops, RTF
  /sim/base_safety std_msgs/String out, latched (base_keep_out > 0): the keep-out's stops, on change
The robot's model, /tf, /tf_static, odom and camera info: sim_bridge/robot_state.py.
"""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool, String
from trajectory_msgs.msg import JointTrajectory

from sim_bridge.commands import TrajectoryPoint
from sim_bridge.config import NODE_NAME, SimConfig
from sim_bridge.pacing import Pacer
from sim_bridge.render import RenderThread
from sim_bridge.sim import SimCore, Snapshot
from xr1_msgs_py import (
    CLOCK_QOS,
    COMMAND_QOS,
    INSTRUCTION_QOS,
    LATCHED_QOS,
    SENSOR_QOS,
    declare_params,
    numpy_to_image,
    numpy_to_joint_state,
    sec_to_stamp,
    stamp_to_sec,
)
from xr1_policy_node.kinematics.names import CAMERA_FRAME_IDS, CAMERAS


def trajectory_points(msg: JointTrajectory) -> list[TrajectoryPoint]:
    return [
        TrajectoryPoint(
            list(p.positions), list(p.velocities), list(p.accelerations),
            p.time_from_start.sec + p.time_from_start.nanosec * 1e-9,
        )
        for p in msg.points
    ]


class SimBridgeNode(Node):
    def __init__(self, cfg: SimConfig, *, context: rclpy.Context | None = None) -> None:
        super().__init__(NODE_NAME, context=context)
        # every config field a typed ROS parameter (overridable by --ros-args)
        self.cfg = cfg = declare_params(self, cfg)
        self.sim = SimCore(cfg)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._pending_reset: dict | None = None
        self.pacer = Pacer(cfg.speed)
        self._rejected_logged = 0

        self.pub_clock = self.create_publisher(Clock, "/clock", CLOCK_QOS)
        self.pub_js = self.create_publisher(JointState, cfg.joint_states_topic, SENSOR_QOS)
        self.pub_task = self.create_publisher(String, cfg.task_topic, LATCHED_QOS)
        self.pub_success = self.create_publisher(Bool, cfg.success_topic, LATCHED_QOS)
        self.pub_milestones = self.create_publisher(String, cfg.milestones_topic, LATCHED_QOS)
        self.pub_stats = self.create_publisher(String, cfg.stats_topic, 10)
        self.pub_safety = (self.create_publisher(String, cfg.base_safety_topic, LATCHED_QOS)
                           if self.sim.keep_out is not None else None)
        self._last_safety: tuple[bool, int] | None = None
        self.pub_instruction = (
            self.create_publisher(String, cfg.instruction_topic, INSTRUCTION_QOS)
            if cfg.publish_instruction else None)
        topics = cfg.camera_topics()
        self.robot_state = self._robot_state(cfg, topics) if cfg.robot_state_enabled else None
        self._next_tf = -math.inf
        self._frame_ids = {k: cfg.frame_prefix + frame for k, frame in CAMERA_FRAME_IDS.items()}
        self.pub_images = {}
        self.renderer: RenderThread | None = None
        if cfg.cameras_enabled:
            self.pub_images = {k: self.create_publisher(Image, t, SENSOR_QOS)
                               for k, t in topics.items()}
            self.renderer = RenderThread(
                self.sim.model, cfg.camera_width, cfg.camera_height,
                CAMERAS, self._publish_images, cfg.camera_msaa_samples)
            self.renderer.start()

        self.create_subscription(JointTrajectory, cfg.trajectory_topic, self._on_trajectory,
                                 COMMAND_QOS)
        if cfg.cmd_vel_stamped:  # as Jazzy's diff_drive / mecanum controllers take it
            self.create_subscription(TwistStamped, cfg.cmd_vel_topic,
                                     lambda m: self._on_twist(m.twist), COMMAND_QOS)
        else:
            self.create_subscription(Twist, cfg.cmd_vel_topic, self._on_twist, COMMAND_QOS)
        self.create_subscription(String, cfg.reset_topic, self._on_reset, 10)
        self.create_timer(1.0, self._publish_stats)

        self.expert = None
        self._chunk_id = 0
        if cfg.expert_enabled:
            from xr1_msgs.msg import ActionChunk

            from sim_bridge.expert import ScriptedExpert
            from sim_bridge.expert_handover import HandoverExpert
            from xr1_msgs_py import CHUNK_QOS

            self.expert = (HandoverExpert if cfg.task == "handover" else ScriptedExpert)(self.sim)
            self.expert.reset()
            self.pub_chunk = self.create_publisher(ActionChunk, cfg.action_chunk_topic, CHUNK_QOS)

        self._last_milestones = ""
        self._last_success: bool | None = None
        self._publish_episode()
        self._thread = threading.Thread(target=self._physics_loop, name="sim_physics",
                                        daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"sim bridge up: {len(self.sim.index.joint_order)} joints, speed {cfg.speed or 'max'}, "
            f"cameras {'on' if cfg.cameras_enabled else 'off'}, episode 0: "
            f"'{self.sim.spec.instruction if self.sim.spec else ''}'")

    def _robot_state(self, cfg: SimConfig, topics: dict[str, str]):  # noqa: ANN202
        from sim_bridge.robot_state import RobotStatePublisher
        from xr1_policy_node.kinematics import RobotDescription
        from xr1_policy_node.kinematics.urdf import robot_urdf

        # the URDF of the robot inside the compiled scene: the MJCF the physics runs
        urdf = robot_urdf(RobotDescription.load(cfg.resolve(cfg.robot_yaml)), self.sim.model)
        cameras = ({k: (cam, CAMERA_FRAME_IDS[k], topics[k]) for k, cam in CAMERAS.items()}
                   if cfg.cameras_enabled else {})
        return RobotStatePublisher(
            self, self.sim.model, urdf, frame_prefix=cfg.frame_prefix,
            description_topic=cfg.robot_description_topic, odom_topic=cfg.odom_topic,
            cameras=cameras, width=cfg.camera_width, height=cfg.camera_height)

    # --- commands in (callback thread) ---
    def _on_trajectory(self, msg: JointTrajectory) -> None:
        stamp = stamp_to_sec(msg.header.stamp)
        with self._lock:
            before = self.sim.rejections.total
            self.sim.submit_trajectory(list(msg.joint_names), trajectory_points(msg),
                                       None if stamp == 0.0 else stamp)
            rejected = self.sim.rejections.total > before
        if rejected:
            self._log_rejection("trajectory")

    def _on_twist(self, msg: Twist) -> None:
        with self._lock:
            before = self.sim.rejections.total
            self.sim.submit_twist(msg.linear.x, msg.linear.y, msg.angular.z)
            rejected = self.sim.rejections.total > before
        if rejected:
            self._log_rejection("cmd_vel")

    def _log_rejection(self, what: str) -> None:
        self.get_logger().warning(
            f"rejected {what} ({self.sim.rejections.total} so far): "
            f"{self.sim.rejections.last_reason}; holding", throttle_duration_sec=1.0)

    def _on_reset(self, msg: String) -> None:
        try:
            req = json.loads(msg.data) if msg.data.strip() else {}
            if not isinstance(req, dict) or set(req) - {"seed", "target"}:
                raise ValueError("expected {} or {\"seed\": int, \"target\": \"red\"|\"green\"}")
            if "seed" in req and not isinstance(req["seed"], int):
                raise ValueError("seed must be an integer")
        except ValueError as err:
            self.get_logger().error(f"bad /sim/reset request {msg.data!r}: {err}")
            return
        with self._lock:
            self._pending_reset = req

    # --- physics loop (own thread) ---
    def _physics_loop(self) -> None:
        try:
            self._physics_steps()
        except Exception as err:  # a publish after rclpy shut down ends the loop quietly
            if self.context.ok():
                self.get_logger().fatal(f"physics loop died: {err!r}")
                raise

    def _physics_steps(self) -> None:
        cfg = self.cfg
        js_period = 1.0 / cfg.joint_state_rate_hz
        cam_period = 1.0 / cfg.camera_rate_hz
        chunk_period = cfg.expert_replan_steps * cfg.expert_chunk_dt
        next_js = next_cam = next_chunk = self.sim.time
        self.pacer.start(self.sim.time)
        while not self._stop.is_set():
            snap: Snapshot | None = None
            js = None
            chunk = None
            with self._lock:
                reset = self._pending_reset
                self._pending_reset = None
                if reset is not None:
                    try:
                        self.sim.reset(reset.get("seed"), reset.get("target"))
                    except ValueError as err:
                        self.get_logger().error(f"reset failed: {err}")
                    if self.expert is not None:
                        self.expert.reset()
                    next_js = next_cam = next_chunk = self.sim.time
                    self.pacer.start(self.sim.time)
                milestones = self.sim.step_control()
                now = self.sim.time
                if now + 1e-9 >= next_js:
                    js = self.sim.joint_state()
                    next_js += js_period * max(1, int((now - next_js) / js_period) + 1)
                if self.renderer is not None and now + 1e-9 >= next_cam:
                    snap = self.sim.snapshot()
                    next_cam += cam_period * max(1, int((now - next_cam) / cam_period) + 1)
                if self.expert is not None and now + 1e-9 >= next_chunk:
                    chunk = (self.expert.chunk(30, cfg.expert_chunk_dt), self.sim.joint_state(),
                             self.sim.episode_id)
                    next_chunk += chunk_period
                ms_json = milestones.to_json()
                success = milestones.success
                safety = self.sim.keep_out.report() if self.sim.keep_out is not None else None
            if reset is not None:
                self._publish_episode()
            self.pub_clock.publish(Clock(clock=sec_to_stamp(now)))
            if js is not None:
                msg = numpy_to_joint_state(js.names, js.position, js.velocity, js.effort,
                                           stamp=js.stamp)
                self.pub_js.publish(msg)
                period = 1.0 / self.cfg.tf_rate_hz
                # tf and odom at the joint state's stamp, at most tf_rate_hz (and at once
                # when the clock went back: a reset)
                if self.robot_state is not None and (js.stamp >= self._next_tf - 1e-9
                                                     or js.stamp < self._next_tf - 2 * period):
                    self._next_tf = js.stamp + period
                    self.robot_state.publish_joint_state(js, msg.header.stamp)
            if snap is not None and self.renderer is not None:
                self.renderer.post(snap)
            if chunk is not None:
                self._publish_chunk(*chunk)
            if ms_json != self._last_milestones:
                self._last_milestones = ms_json
                self.pub_milestones.publish(String(data=ms_json))
            if safety is not None:
                self._publish_safety(safety, now)
            if success != self._last_success:
                self._last_success = success
                self.pub_success.publish(Bool(data=success))
            self.pacer.wait(now)

    # --- out ---
    def _publish_images(self, snap: Snapshot, images: dict[str, np.ndarray]) -> None:
        try:
            for key, img in images.items():
                msg = numpy_to_image(img, "rgb8", stamp=snap.time,
                                     frame_id=self._frame_ids[key])
                self.pub_images[key].publish(msg)
                if self.robot_state is not None:
                    self.robot_state.publish_camera_info(key, msg.header)
        except Exception:
            # Ctrl-C shuts rclpy down before spin() stops this thread: a frame in flight then
            # fails to publish, which is the end of the run, not an error
            if self.context.ok():
                raise

    def _publish_chunk(self, chunk, ref, episode_id: int) -> None:  # noqa: ANN001
        from xr1_msgs_py import ActionChunkData, JointArrays, chunk_to_msg

        self._chunk_id += 1
        data = ActionChunkData(
            actions=chunk.actions, stamp=chunk.stamp, chunk_id=self._chunk_id,
            episode_id=episode_id, step_dt=chunk.step_dt,
            layout_version=str(self.expert.codec.layout.version),
            reference=JointArrays(ref.names, ref.position, ref.velocity, ref.effort, ref.stamp),
            source="scripted_expert", inference_latency=0.0)
        self.pub_chunk.publish(chunk_to_msg(data))

    def _publish_episode(self) -> None:
        spec = self.sim.spec
        if spec is None:
            return
        task = json.loads(spec.to_json())
        task["timeout_s"] = self.cfg.episode_timeout_s  # for evaluators: 0 = no limit
        self.pub_task.publish(String(data=json.dumps(task, sort_keys=True)))
        if self.pub_instruction is not None:
            self.pub_instruction.publish(String(data=spec.instruction))
        self.get_logger().info(f"episode {spec.episode_id}: '{spec.instruction}'")

    def _publish_safety(self, report: dict, now: float) -> None:
        """On each change of the keep-out's state: /sim/base_safety, and a warning per stop."""
        key = (bool(report["stopped"]), int(report["stops"]))
        if key == self._last_safety:
            return
        if self._last_safety is not None and key[1] > self._last_safety[1]:
            self.get_logger().warning(
                f"base keep-out: stopped the base {report['clearance']:.3f} m from the table "
                f"(keep-out {report['keep_out']} m, stop {key[1]}) at sim time {now:.2f} s")
        self._last_safety = key
        self.pub_safety.publish(String(data=json.dumps({**report, "stamp": now}, sort_keys=True)))

    def _publish_stats(self) -> None:
        with self._lock:
            stats = self.sim.stats()
        stats["real_time_factor"] = self.pacer.real_time_factor(stats["time"])
        stats["pacer_overruns"] = self.pacer.overruns
        if self.renderer is not None:
            r = self.renderer
            stats.update(frames=r.frames, frames_dropped=r.dropped,
                         render_ms=1e3 * r.render_seconds / max(r.frames, 1))
        self.pub_stats.publish(String(data=json.dumps(stats)))

    def shutdown(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        if self.renderer is not None:
            self.renderer.stop()


def spin(cfg: SimConfig, args: list[str] | None = None) -> None:
    """Init rclpy, run the bridge until Ctrl-C or shutdown, clean up."""
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = None
    try:
        node = SimBridgeNode(cfg)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
        time.sleep(0)  # let daemon threads see the stop flag

"""Record scripted-expert demonstrations through the normal ROS topics into rosbag2 MCAP.

One process, two rclpy nodes on one executor (real DDS, no mocks):
  * `xr1_demo_driver` steps the MuJoCo sim core with the scripted expert and publishes what the
    bridge publishes: the three camera Images, /joint_states, /clock, /instruction, /sim/task,
    /sim/milestones, and the expert's chunks on /xr1/action_chunk (source "scripted_expert");
  * `xr1_demo_recorder` subscribes to those topics raw, exactly like the `record` CLI, and
    hands the CDR bytes to the crash-safe `EpisodeRecorder` (one bag per episode).
The driver waits until the recorder has received each frame before stepping on (flow
control), so recording runs faster than real time without losing best-effort images.

The expert emits a chunk at every camera frame (one training sample each); every
`exec_every`-th chunk is executed, optionally with a small constant EE offset (`noise_m`), so
the data also shows the expert correcting from states slightly off its plan (DART-style).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_bridge.commands import TrajectoryPoint
from sim_bridge.config import SimConfig, load_config
from xr1_msgs_py.matching import wait_for_subscribers
from xr1_policy_node.kinematics.names import CAMERA_FRAME_IDS, CAMERAS
from xr1_policy_node.recording.demo_format import (
    CAMERA_TOPICS,
    CHUNK_TOPIC,
    EXEC_EVERY,
    INSTRUCTION_TOPIC,
    JOINT_STATES_TOPIC,
    MILESTONES_TOPIC,
    ODOM_TOPIC,
    ROBOT_DESCRIPTION_TOPIC,
    TASK_TOPIC,
    bag_name,
)
from xr1_policy_node.sim_loop.eval.run import parse_seeds

LAYOUT_VERSION = "1"
GRIPPER_PHASES = ("close", "settle", "open")  # expert phases in which the fingers act
EXPERT_SOURCE = "scripted_expert"


@dataclass(frozen=True)
class DemoOptions:
    horizon: int = 30  # H, actions per chunk
    action_dt: float = 1.0 / 30.0  # s between actions (the chunk's step_dt on the wire)
    # execute every k-th published chunk; the reader assumes this value (ReaderOptions)
    exec_every: int = EXEC_EVERY
    noise_m: float = 0.005  # std of the constant EE offset added to executed chunks, m
    settle_s: float = 0.5  # keep recording this long after success
    extra_s: float = 2.0  # give up this long after the plan ends
    frame_timeout_s: float = 10.0  # max wait for the recorder to receive one frame
    max_frames: int = 0  # stop after this many camera frames (0: the whole episode)
    # "markov": every chunk planned from the measured state (expert_markov.py); "linear":
    # constant-speed segments on the clock (expert_linear.py); "min_jerk": the sim's own expert.
    expert: str = "markov"
    # False: the bag holds only what the bridge publishes (cameras, joint states, the task,
    # milestones), as a teleoperator's recording would: train from it with a topic map
    record_chunks: bool = True


@dataclass(frozen=True)
class DemoResult:
    path: Path
    seed: int
    target: str
    success: bool
    frames: int
    sim_time: float
    wall_time: float
    dropped: int  # messages the recorder did not receive or could not write


class DemoRecorder:
    """Owns the sim, expert, renderer and the two nodes; `record(seed, out)` per episode."""

    def __init__(self, cfg: SimConfig, options: DemoOptions | None = None) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from sim_bridge.expert import ScriptedExpert
        from sim_bridge.render import CameraRenderer
        from sim_bridge.sim import SimCore
        from xr1_policy_node.kinematics.chunk_solver import ChunkSolver

        from .expert_linear import LinearExpert
        from .expert_markov import MarkovExpert

        self.cfg = cfg
        self.opt = options or DemoOptions()
        self.sim = SimCore(cfg)
        experts = {"markov": MarkovExpert, "linear": LinearExpert, "min_jerk": ScriptedExpert}
        if cfg.task == "handover":  # the whole robot's task has its own (Markov) expert
            from sim_bridge.expert_handover import HandoverExpert

            experts = {"markov": HandoverExpert}
        if self.opt.expert not in experts:
            raise ValueError(f"expert must be one of {sorted(experts)}, got {self.opt.expert!r}")
        self.expert = experts[self.opt.expert](self.sim)
        self.ik = ChunkSolver(self.expert.codec.desc)  # the IK the policy node runs
        self.renderer = CameraRenderer(self.sim.model, cfg.camera_width, cfg.camera_height, CAMERAS,
                                       cfg.camera_msaa_samples)
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.pub_node = rclpy.create_node("xr1_demo_driver", context=self.ctx)
        self.rec_node = rclpy.create_node("xr1_demo_recorder", context=self.ctx)
        self.exe = SingleThreadedExecutor(context=self.ctx)
        self.exe.add_node(self.pub_node)
        self.exe.add_node(self.rec_node)
        self._make_publishers()
        self.robot_state = self._robot_state(cfg)
        self._recorder = None
        self._received: dict[str, int] = {}
        self._make_subscriptions()
        self._chunk_id = 0
        self._twist_plan: tuple[float, np.ndarray] | None = None  # (start s, (H, 3) base twist)
        self._rng = np.random.default_rng(0)
        self.published: list[tuple[float, np.ndarray, np.ndarray]] = []  # (stamp, actions, ref q)

    # --- ROS wiring ---------------------------------------------------------------------
    def _make_publishers(self) -> None:
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Image, JointState
        from std_msgs.msg import String
        from xr1_msgs.msg import ActionChunk

        from xr1_msgs_py import CHUNK_QOS, CLOCK_QOS, INSTRUCTION_QOS, LATCHED_QOS, SENSOR_QOS

        n = self.pub_node
        self.pub_images = {k: n.create_publisher(Image, t, SENSOR_QOS) for k, t in CAMERA_TOPICS.items()}
        self.pub_js = n.create_publisher(JointState, JOINT_STATES_TOPIC, SENSOR_QOS)
        self.pub_clock = n.create_publisher(Clock, "/clock", CLOCK_QOS)
        self.pub_instruction = n.create_publisher(String, INSTRUCTION_TOPIC, INSTRUCTION_QOS)
        self.pub_chunk = n.create_publisher(ActionChunk, CHUNK_TOPIC, CHUNK_QOS)
        self.pub_task = n.create_publisher(String, TASK_TOPIC, LATCHED_QOS)
        self.pub_milestones = n.create_publisher(String, MILESTONES_TOPIC, LATCHED_QOS)

    def _robot_state(self, cfg: SimConfig):  # noqa: ANN202 - a sim_bridge type, imported late
        """The bridge's robot-state publisher: /odom (recorded, the base's motion) and /tf."""
        from sim_bridge.robot_state import RobotStatePublisher
        from xr1_policy_node.kinematics import RobotDescription
        from xr1_policy_node.kinematics.urdf import robot_urdf

        urdf = robot_urdf(RobotDescription.load(cfg.resolve(cfg.robot_yaml)), self.sim.model)
        return RobotStatePublisher(self.pub_node, self.sim.model, urdf, frame_prefix="",
                                   description_topic=ROBOT_DESCRIPTION_TOPIC,
                                   odom_topic=ODOM_TOPIC, cameras={},
                                   width=cfg.camera_width, height=cfg.camera_height)

    def _make_subscriptions(self) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image, JointState
        from std_msgs.msg import String
        from xr1_msgs.msg import ActionChunk

        from xr1_msgs_py import LATCHED_QOS

        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        best_effort = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.topics = {
            **{t: ("sensor_msgs/msg/Image", Image, best_effort) for t in CAMERA_TOPICS.values()},
            JOINT_STATES_TOPIC: ("sensor_msgs/msg/JointState", JointState, best_effort),
            ODOM_TOPIC: ("nav_msgs/msg/Odometry", Odometry, reliable),
            INSTRUCTION_TOPIC: ("std_msgs/msg/String", String, reliable),
            **({CHUNK_TOPIC: ("xr1_msgs/msg/ActionChunk", ActionChunk, reliable)}
               if self.opt.record_chunks else {}),
            TASK_TOPIC: ("std_msgs/msg/String", String, LATCHED_QOS),
            MILESTONES_TOPIC: ("std_msgs/msg/String", String, LATCHED_QOS),
        }
        for topic, (type_name, cls, qos) in self.topics.items():
            def callback(data, topic=topic, type_name=type_name) -> None:
                self._received[topic] = self._received.get(topic, 0) + 1
                if self._recorder is not None:
                    self._recorder.write_serialized(topic, type_name, data, self._now_ns)
            self.rec_node.create_subscription(cls, topic, callback, qos, raw=True)

    def _wait_matched(self, timeout_s: float = 10.0) -> None:
        """Wait until every publisher sees the recorder's subscription (discovery)."""
        pubs = [*self.pub_images.values(), self.pub_js, self.robot_state.pub_odom,
                self.pub_instruction,
                *([self.pub_chunk] if self.opt.record_chunks else []),
                self.pub_task, self.pub_milestones]
        missing = wait_for_subscribers(pubs, timeout_s,
                                       wait=lambda: self.exe.spin_once(timeout_sec=0.02))
        if missing:
            raise TimeoutError(f"demo recorder: {missing} not matched within {timeout_s} s "
                               "(DDS discovery)")

    def _drain(self, quiet_s: float = 0.3, timeout_s: float = 5.0) -> None:
        """Let late messages of the previous episode arrive (and be discarded) first."""
        deadline = time.monotonic() + timeout_s
        last, quiet_since = sum(self._received.values()), time.monotonic()
        while time.monotonic() - quiet_since < quiet_s and time.monotonic() < deadline:
            self.exe.spin_once(timeout_sec=0.02)
            now = sum(self._received.values())
            if now != last:
                last, quiet_since = now, time.monotonic()

    def _flush(self, expected: dict[str, int], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while any(self._received.get(t, 0) < n for t, n in expected.items()):
            if time.monotonic() > deadline:
                return  # the gap stays in the recording; the reader reports it
            self.exe.spin_once(timeout_sec=0.01)

    # --- one episode ----------------------------------------------------------------------
    def record(self, seed: int, out: Path | str, target: str | None = None) -> DemoResult:
        from std_msgs.msg import String

        from xr1_policy_node.recording import EpisodeRecorder

        out = Path(out)
        t_wall = time.monotonic()
        self._wait_matched()
        self._drain()
        sim, opt = self.sim, self.opt
        sim.episode_id = -1  # episode 0 of `seed`: the (seed, 0) stream, as a fresh bridge would
        spec = sim.reset(seed, target)
        self.expert.reset()
        self._rng = np.random.default_rng([seed, 7])
        self._received = {}
        self.published = []
        self._now_ns = int(sim.time * 1e9)
        self._recorder = EpisodeRecorder(out, queue_size=8192, custom_data={
            "xr1_demo_seed": str(seed), "xr1_demo_expert": opt.expert,
            "xr1_demo_sim_config": json.dumps(_task_fields(self.cfg))})
        expected: dict[str, int] = {}

        def sent(topic: str) -> None:
            if topic in self.topics:  # what the recorder subscribes to, it must have heard
                expected[topic] = expected.get(topic, 0) + 1

        self.pub_task.publish(String(data=spec.to_json()))
        sent(TASK_TOPIC)
        self.pub_instruction.publish(String(data=spec.instruction))
        sent(INSTRUCTION_TOPIC)
        self._flush(expected, opt.frame_timeout_s)

        cam_period = 1.0 / self.cfg.camera_rate_hz
        t0, next_frame, frame = sim.time, sim.time, 0
        success_at: float | None = None
        m = sim.task.milestones
        while sim.time - t0 < self.expert.duration + opt.extra_s:
            if opt.max_frames and frame >= opt.max_frames:
                break
            if sim.time + 1e-9 >= next_frame:
                self._publish_frame(frame, spec.episode_id, sent)
                self._flush(expected, opt.frame_timeout_s)
                frame += 1
                next_frame += cam_period
            self._drive_base()
            m = sim.step_control()
            if m.placed and success_at is None:
                success_at = sim.time
            if success_at is not None and sim.time - success_at >= opt.settle_s:
                break
        self._twist_plan = None
        self.pub_milestones.publish(String(data=m.to_json()))
        sent(MILESTONES_TOPIC)
        self._flush(expected, opt.frame_timeout_s)
        missing = sum(max(0, n - self._received.get(t, 0)) for t, n in expected.items())
        stats = self._recorder.close()
        self._recorder = None
        if stats.error:
            raise RuntimeError(f"recording {out} failed: {stats.error}")
        dropped = missing + stats.dropped_queue_full + stats.dropped_bad_message
        return DemoResult(out, seed, spec.target, bool(m.placed), frame, sim.time - t0,
                          time.monotonic() - t_wall, dropped)

    def _publish_frame(self, frame: int, episode_id: int, sent) -> None:
        from rosgraph_msgs.msg import Clock

        from xr1_msgs_py import (
            ActionChunkData,
            JointArrays,
            chunk_to_msg,
            numpy_to_image,
            numpy_to_joint_state,
            sec_to_stamp,
        )

        sim, opt = self.sim, self.opt
        now = sim.time
        self._now_ns = int(round(now * 1e9))
        self.pub_clock.publish(Clock(clock=sec_to_stamp(now)))
        js = sim.joint_state()
        js_msg = numpy_to_joint_state(js.names, js.position, js.velocity, js.effort, stamp=js.stamp)
        self.pub_js.publish(js_msg)
        sent(JOINT_STATES_TOPIC)
        self.robot_state.publish_joint_state(js, js_msg.header.stamp)  # odom, as the bridge
        sent(ODOM_TOPIC)
        for key, img in self.renderer.render(sim.snapshot()).items():
            self.pub_images[key].publish(numpy_to_image(img, "rgb8", stamp=now,
                                                        frame_id=CAMERA_FRAME_IDS[key]))
            sent(CAMERA_TOPICS[key])
        chunk = self.expert.chunk(opt.horizon, opt.action_dt)
        ref = JointArrays(tuple(sim.index.joint_order), chunk.reference_q, stamp=now)
        self.pub_chunk.publish(chunk_to_msg(ActionChunkData(
            actions=chunk.actions, stamp=now, chunk_id=self._chunk_id, episode_id=episode_id,
            step_dt=opt.action_dt, layout_version=LAYOUT_VERSION, reference=ref,
            source=EXPERT_SOURCE)))
        sent(CHUNK_TOPIC)
        self.published.append((now, np.array(chunk.actions), np.array(chunk.reference_q)))
        self._chunk_id += 1
        if frame % opt.exec_every == 0:
            self._execute(chunk.actions, chunk.reference_q, chunk.phase)

    def _execute(self, actions: np.ndarray, reference_q: np.ndarray, phase: str = "") -> None:
        """Send the chunk (plus a constant EE offset) to the sim's trajectory follower.

        No offset while the fingers close or open: it would only shove the cube sideways.
        """
        sim, opt = self.sim, self.opt
        acts = np.array(actions, dtype=np.float64)
        quiet = getattr(self.expert, "quiet_phases", GRIPPER_PHASES)
        if opt.noise_m > 0 and phase not in quiet:
            offset = self._rng.normal(0.0, opt.noise_m, size=3)
            # the offset is in each arm's reference EE frame (the layout's 0:3 and 7:10 slices)
            acts[:, 0:3] += offset
            acts[:, 7:10] += offset
        cols = np.flatnonzero(sim.index.position_mask)
        names = list(sim.index.position_joints)
        plan = self.ik.solve(acts, reference_q, sim.joint_positions())
        q = plan.positions
        points = [TrajectoryPoint(list(q[i, cols]), (), (), (i + 1) * opt.action_dt)
                  for i in range(acts.shape[0])]
        if sim.submit_trajectory(names, points) is None:
            raise RuntimeError(f"expert trajectory rejected: {sim.rejections.last_reason}")
        if np.any(plan.base_twist):  # the chunk drives the base: its twist step by step
            self._twist_plan = (sim.time, plan.base_twist)
        elif self._twist_plan is not None:
            self._twist_plan = None
            sim.submit_twist(0.0, 0.0, 0.0)

    def _drive_base(self) -> None:
        """The executing chunk's base twist of this control period on the sim's cmd_vel."""
        if self._twist_plan is None:
            return
        start, twist = self._twist_plan
        i = min(int((self.sim.time - start) / self.opt.action_dt + 1e-9), len(twist) - 1)
        self.sim.submit_twist(*(float(v) for v in twist[i]))

    def close(self) -> None:
        import rclpy

        self.renderer.close()
        self.exe.shutdown()
        self.pub_node.destroy_node()
        self.rec_node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _task_fields(cfg: SimConfig) -> dict[str, float]:
    names = ("cube_x_min", "cube_x_max", "cube_y_min", "cube_y_max", "cube_yaw_range",
             "cube_min_separation", "bin_x", "bin_y", "bin_jitter")
    return {n: getattr(cfg, n) for n in names}


def record_demos(cfg: SimConfig, seeds: list[int], out_dir: Path | str,
                 options: DemoOptions | None = None, progress: bool = True,
                 all_targets: bool = False) -> list[DemoResult]:
    """One bag per seed, `out_dir/demo_<seed>`; existing bags are kept (resumable). Each is
    written under `<out_dir>.partial/` and moved into out_dir once closed, so a run stopped
    mid-episode leaves no half-written bag for the next run to keep or a trainer to read.

    all_targets: one bag per seed and cube, `demo_<seed>_<colour>`: the same scene with each
    cube named (the sim's canonical phrasing), so only the instruction tells them apart.
    """
    from tqdm import tqdm

    from sim_bridge.task import COLORS

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    partial = out_dir.with_name(out_dir.name + ".partial")  # shared by parallel workers: kept
    rec = DemoRecorder(cfg, options)
    results = []
    jobs = [(s, t) for s in seeds for t in (COLORS if all_targets else (None,))]
    try:
        bar = tqdm(jobs, desc="demos", unit="ep", disable=not progress)
        ok = 0
        for seed, target in bar:
            path = out_dir / bag_name(seed, target)
            if path.exists():
                continue
            writing = partial / path.name
            if writing.exists():  # left by a stopped run
                shutil.rmtree(writing)
            partial.mkdir(exist_ok=True)
            r = rec.record(seed, writing, target)
            writing.rename(path)
            r = dataclasses.replace(r, path=path)
            results.append(r)
            ok += r.success
            bar.set_postfix(success=f"{ok}/{len(results)}", wall=f"{r.wall_time:.1f}s")
    finally:
        rec.close()
    return results


def record_command(args: argparse.Namespace) -> int:
    """`python -m xr1_policy_node.data record ...` (its arguments are parsed there)."""
    if args.workers > 1:
        return _record_in_parallel(args)
    results = record_demos(load_config(args.sim_config), list(parse_seeds(args.seeds)), args.out,
                           DemoOptions(noise_m=args.noise, expert=args.expert,
                                       max_frames=args.max_frames,
                                       record_chunks=not args.no_chunk_topic),
                           all_targets=args.all_targets)
    ok = sum(r.success for r in results)
    print(f"recorded {len(results)} episodes into {args.out}: {ok} succeeded, "
          f"{sum(r.dropped for r in results)} messages dropped")
    return 0


def _record_in_parallel(args) -> int:
    """Split the seeds over `workers` child recorders. Each gets a domain id of its own: the
    driver and recorder of one process use the bridge's topic names, so two recorders on one
    domain would record each other's frames. A bag depends only on its seed, so the result is
    the same as one process recording them all."""
    seeds = list(parse_seeds(args.seeds))
    parts = [seeds[i::args.workers] for i in range(args.workers)]
    base = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    procs = []
    for i, part in enumerate(p for p in parts if p):
        cmd = ["record", "--sim-config", args.sim_config, "--seeds", ",".join(map(str, part)),
               "--out", args.out, "--noise", repr(args.noise), "--expert", args.expert,
               "--max-frames", str(args.max_frames), *(["--all-targets"] if args.all_targets else []),
               *(["--no-chunk-topic"] if args.no_chunk_topic else [])]
        env = dict(os.environ, ROS_DOMAIN_ID=str((base + 1 + i) % 100))
        procs.append(subprocess.Popen([sys.executable, "-m", "xr1_policy_node.data", *cmd], env=env))
    codes = [p.wait() for p in procs]
    return max(codes)

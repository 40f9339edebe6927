"""PlanPublisher: what the node plans and what the arms did, for RViz and Foxglove.

For every chunk the node starts executing: each arm's planned EE path (`xr1/plan/<arm>`,
nav_msgs/Path) and the plan as markers (`xr1/plan/markers`); and at `sample_hz` the EE path
of the last `history_s` seconds (`xr1/executed/<arm>`). Poses are in the base frame; the
messages are built in xr1_msgs_py.plan.

Off the control process: the tick calls `watch()` under the node's lock, which only compares
a chunk id and puts the chunk's arrays (a few kB) on a bounded multiprocessing queue (never
blocks; a full queue drops the item). A spawned process of its own, with an rclpy context and
node of its own in the node's namespace, decodes the chunk (the action codec: the policy's EE
targets, the same the IK solved for), runs the forward kinematics of the measured states,
builds the messages and publishes. When it falls behind it skips to the newest plan. It ends
when the node closes it, or when the node is gone.

Why a process: as a thread it shared the GIL with the tick. Building a chunk's messages held
the GIL about 12 ms, an executed-path update about 5 ms (rclpy message objects, field by
field), and the tick waited: control-period p99 24.0 ms with plans against 19.3 ms without
(node bench, 2-core machine, session 25). The executed paths still go out at `publish_hz`
(2 Hz) from samples at `sample_hz`.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import queue
from collections import deque
from dataclasses import dataclass

import numpy as np

from xr1_msgs_py import qos, topics
from xr1_msgs_py.plan import (
    BASE_FRAME,
    ArmPlan,
    PlanView,
    executed_path_msg,
    plan_markers,
    plan_path_msg,
)
from xr1_policy_node.kinematics import ActionCodec, RobotDescription

QUEUE_SIZE = 64  # plans and state samples waiting for the plan process; beyond: dropped


@dataclass(frozen=True)
class PlanChunk:
    """What the plan process needs of a chunk (picklable; the scheduler's Chunk is not sent)."""

    actions: np.ndarray
    reference_q: np.ndarray
    chunk_id: int
    episode_id: int
    stamp: float
    step_dt: float
    prefix_length: int
    source: str


class PlanPublisher:
    """`node`: the rclpy node the plans belong to (topics relative to its namespace, resolved
    here with its remaps). `desc_path`: its robot description (robot.yaml), loaded again by the
    plan process. `frame_id`: the base frame the poses are in (the bridge's `frame_prefix` +
    base_link)."""

    def __init__(self, node, desc_path: str, frame_id: str = BASE_FRAME,
                 history_s: float = 5.0, sample_hz: float = 10.0,
                 publish_hz: float = 2.0) -> None:
        desc = RobotDescription.load(desc_path)
        names = {"plan": {arm: node.resolve_topic_name(topics.PLAN_PATHS[arm])
                          for arm in desc.arms if arm in topics.PLAN_PATHS},
                 "executed": {arm: node.resolve_topic_name(topics.EXECUTED_PATHS[arm])
                              for arm in desc.arms if arm in topics.EXECUTED_PATHS},
                 "markers": node.resolve_topic_name(topics.PLAN_MARKERS)}
        self._sample_dt = 1.0 / sample_hz
        self._next_sample = -math.inf
        self._last_chunk: tuple[int, int] | None = None
        self.dropped = 0  # items the full queue did not take
        self._closed = False
        ctx = mp.get_context("spawn")  # not fork: this process runs rclpy threads
        self._queue = ctx.Queue(QUEUE_SIZE)
        self._proc = ctx.Process(
            target=_plan_main, name="xr1-plans", daemon=True,
            args=(self._queue, os.getpid(), desc_path, names, node.get_name() + "_plans",
                  node.get_namespace(), frame_id, history_s, publish_hz))
        self._proc.start()

    # ------------------------------------------------------------------ the control thread
    def watch(self, ctl, now: float) -> None:
        """Called by the tick under the node's lock: queue a chunk the scheduler started and,
        every sample period, the latest measured state. Never blocks."""
        ch = ctl.scheduler.chunk
        if ch is not None and (ch.episode_id, ch.chunk_id) != self._last_chunk:
            self._last_chunk = (ch.episode_id, ch.chunk_id)
            self._put(("plan", PlanChunk(ch.actions, ch.reference_q, ch.chunk_id, ch.episode_id,
                                         ch.stamp, ch.step_dt, int(ch.prefix_length), ch.source),
                       max(ctl.scheduler.index(), 0)))
        elif ch is None:
            self._last_chunk = None
        if now >= self._next_sample:
            self._next_sample = now + self._sample_dt
            state = ctl.buffer.latest_state()
            if state is not None:
                self._put(("state", *state))

    def _put(self, item) -> None:
        if self._closed:
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:  # the plan process is behind (or gone): the tick does not wait
            self.dropped += 1

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def close(self) -> None:
        if self._closed:
            return
        self._put(None)
        self._closed = True
        self._proc.join(timeout=3.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=2.0)
        self._queue.close()
        self._queue.cancel_join_thread()  # nothing left worth waiting for at exit


# ---------------------------------------------------------------- the plan process

def _plan_main(q, parent_pid: int, desc_path: str, names: dict, node_name: str,
               namespace: str, frame_id: str, history_s: float, publish_hz: float) -> None:
    """Entry point of the spawned plan process."""
    import signal

    import rclpy

    from xr1_policy_node.runtime.rt_priority import normal_scheduling

    normal_scheduling()  # spawned from a SCHED_FIFO thread it would inherit that
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the node's: it closes this
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    node = rclpy.create_node(node_name, context=ctx, namespace=namespace,
                             enable_rosout=False, start_parameter_services=False)
    builder = _PlanBuilder(node, RobotDescription.load(desc_path), names, frame_id, history_s,
                           publish_hz)
    try:
        while True:
            try:
                items = [q.get(timeout=0.5)]
            except queue.Empty:
                if os.getppid() != parent_pid:  # the node is gone (killed): so are its plans
                    return
                continue
            while True:
                try:
                    items.append(q.get_nowait())
                except queue.Empty:
                    break
            if not builder.handle(items):
                return
    finally:
        node.destroy_node()
        ctx.try_shutdown()


class _PlanBuilder:
    """In the plan process: decodes chunks, keeps the executed paths, publishes."""

    def __init__(self, node, desc: RobotDescription, names: dict, frame_id: str,
                 history_s: float, publish_hz: float) -> None:
        from nav_msgs.msg import Path
        from visualization_msgs.msg import MarkerArray

        self._codec = ActionCodec(desc)
        self._frame = frame_id
        self._publish_dt = 1.0 / publish_hz
        self._next_publish = -math.inf  # node clock of the newest sample the last publish had
        self._history_s = history_s
        self._history: dict[str, deque] = {arm: deque() for arm in desc.arms}
        # Gripper closed below the middle of its range.
        self._grip_mid = {arm: 0.5 * (desc.limits.lower[desc.index(spec.gripper)]
                                      + desc.limits.upper[desc.index(spec.gripper)])
                          for arm, spec in desc.arms.items() if spec.gripper}
        pub = node.create_publisher
        self._plan_pubs = {arm: pub(Path, t, qos.PLAN_QOS) for arm, t in names["plan"].items()}
        self._exec_pubs = {arm: pub(Path, t, qos.PLAN_QOS)
                           for arm, t in names["executed"].items()}
        self._marker_pub = pub(MarkerArray, names["markers"], qos.PLAN_QOS)
        self._log = node.get_logger()
        self.published_plans = 0

    def handle(self, items: list) -> bool:
        """One batch off the queue; False when told to stop."""
        plans = [it for it in items if it is not None and it[0] == "plan"]
        try:
            for it in items:
                if it is None:
                    return False
                if it[0] == "state":
                    self._add_state(it[1], it[2])
            if plans:  # behind: only the newest plan is worth drawing
                self._publish_plan(*plans[-1][1:])
            self._publish_executed()  # at most publish_hz
        except Exception as e:  # a visualisation must never take the node down
            self._log.error(f"plan publisher: {type(e).__name__}: {e}",
                            throttle_duration_sec=10.0)
        return True

    def view(self, chunk: PlanChunk, start_index: int) -> PlanView:
        """A chunk as xr1_msgs_py.plan draws it: its EE targets and gripper per arm."""
        targets = self._codec.decode(chunk.actions, chunk.reference_q)
        arms = {}
        for arm, ee in targets.ee.items():
            grip = targets.gripper.get(arm)
            closed = (np.asarray(grip) < self._grip_mid[arm]) if (
                grip is not None and arm in self._grip_mid) else np.zeros(0, dtype=bool)
            arms[arm] = ArmPlan(ee=ee, closed=closed)
        return PlanView(chunk.chunk_id, chunk.episode_id, chunk.stamp, chunk.step_dt, arms,
                        prefix_length=int(chunk.prefix_length), start_index=int(start_index),
                        source=chunk.source)

    def _publish_plan(self, chunk: PlanChunk, start_index: int) -> None:
        view = self.view(chunk, start_index)
        for arm, pub in self._plan_pubs.items():
            if arm in view.arms:
                pub.publish(plan_path_msg(view, arm, self._frame))
        self._marker_pub.publish(plan_markers(view, self._frame))
        self.published_plans += 1

    def _add_state(self, q: np.ndarray, stamp: float) -> None:
        hist = next(iter(self._history.values()), None)
        if hist and stamp < hist[-1][1]:  # time went back (restarted sim): a new trail
            for h in self._history.values():
                h.clear()
        for arm, T in self._codec.model.ee_poses(q).items():
            if arm in self._history:
                h = self._history[arm]
                h.append((T, stamp))
                while h[0][1] < stamp - self._history_s:
                    h.popleft()

    def _publish_executed(self) -> None:
        newest = max((h[-1][1] for h in self._history.values() if h), default=None)
        if newest is None or (self._next_publish <= newest < self._next_publish + self._publish_dt):
            return
        self._next_publish = newest
        for arm, pub in self._exec_pubs.items():
            hist = self._history[arm]
            if hist:
                pub.publish(executed_path_msg(np.stack([T for T, _ in hist]),
                                              [t for _, t in hist], self._frame))

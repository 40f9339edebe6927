"""PlanPublisher: what the node plans and what the arms did, for RViz and Foxglove.

For every chunk the node starts executing: each arm's planned EE path (`xr1/plan/<arm>`,
nav_msgs/Path) and the plan as markers (`xr1/plan/markers`); and at `sample_hz` the EE path
of the last `history_s` seconds (`xr1/executed/<arm>`). Poses are in the base frame; the
messages are built in xr1_msgs_py.plan.

Off the control thread: the tick calls `watch()` under the node's lock, which only compares a
chunk id and puts a reference on a queue (no copy, no lock of its own, never blocks). A thread
of its own decodes the chunk (the action codec: the policy's EE targets, the same the IK
solved for), runs the forward kinematics of the measured states, builds the messages and
publishes. When it falls behind it skips to the newest plan.

That thread shares the GIL with the tick: building a chunk's messages holds it ~12 ms, an
executed-path update ~5 ms (rclpy message objects, field by field). So the executed paths go
out at `publish_hz` (2 Hz) from samples at `sample_hz`, and the thread runs at normal priority:
niced, the OS preempted it while it held the GIL and the tick waited (node bench, 2-core machine
at load 7-15: control-period p99 78-145 ms with plans vs 35-41 ms without).
"""

from __future__ import annotations

import math
import queue
import threading
from collections import deque

import numpy as np
from nav_msgs.msg import Path
from visualization_msgs.msg import MarkerArray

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


class PlanPublisher:
    """`node`: the rclpy node the publishers belong to (topics relative to its namespace).
    `frame_id`: the base frame the poses are in (the bridge's `frame_prefix` + base_link)."""

    def __init__(self, node, desc: RobotDescription, frame_id: str = BASE_FRAME,
                 history_s: float = 5.0, sample_hz: float = 10.0,
                 publish_hz: float = 2.0) -> None:
        self._codec = ActionCodec(desc)
        self._desc = desc
        self._frame = frame_id
        self._sample_dt = 1.0 / sample_hz
        self._publish_dt = 1.0 / publish_hz
        self._next_publish = -math.inf  # node clock of the newest sample the last publish had
        self._history_s = history_s
        self._history: dict[str, deque] = {arm: deque() for arm in desc.arms}
        # Gripper closed below the middle of its range.
        self._grip_mid = {arm: 0.5 * (desc.limits.lower[desc.index(spec.gripper)]
                                      + desc.limits.upper[desc.index(spec.gripper)])
                          for arm, spec in desc.arms.items() if spec.gripper}
        pub = node.create_publisher
        self._plan_pubs = {arm: pub(Path, topics.PLAN_PATHS[arm], qos.PLAN_QOS)
                           for arm in desc.arms if arm in topics.PLAN_PATHS}
        self._exec_pubs = {arm: pub(Path, topics.EXECUTED_PATHS[arm], qos.PLAN_QOS)
                           for arm in desc.arms if arm in topics.EXECUTED_PATHS}
        self._marker_pub = pub(MarkerArray, topics.PLAN_MARKERS, qos.PLAN_QOS)
        self._log = node.get_logger()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._last_chunk: tuple[int, int] | None = None
        self._next_sample = -math.inf
        self.published_plans = 0
        self._thread = threading.Thread(target=self._run, name="xr1_plans", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ the control thread
    def watch(self, ctl, now: float) -> None:
        """Called by the tick under the node's lock: queue a chunk the scheduler started and,
        every sample period, the latest measured state. O(1), never blocks."""
        ch = ctl.scheduler.chunk
        if ch is not None and (ch.episode_id, ch.chunk_id) != self._last_chunk:
            self._last_chunk = (ch.episode_id, ch.chunk_id)
            self._queue.put(("plan", ch, max(ctl.scheduler.index(), 0)))
        elif ch is None:
            self._last_chunk = None
        if now >= self._next_sample:
            self._next_sample = now + self._sample_dt
            state = ctl.buffer.latest_state()
            if state is not None:
                self._queue.put(("state", *state))

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=2.0)

    # ------------------------------------------------------------------ the plan thread
    def _run(self) -> None:
        while True:
            items = [self._queue.get()]
            while not self._queue.empty():
                items.append(self._queue.get())
            plans = [it for it in items if it is not None and it[0] == "plan"]
            try:
                for it in items:
                    if it is None:
                        return
                    if it[0] == "state":
                        self._add_state(it[1], it[2])
                if plans:  # behind: only the newest plan is worth drawing
                    self._publish_plan(*plans[-1][1:])
                self._publish_executed()  # at most publish_hz
            except Exception as e:  # a visualisation must never take the node down
                self._log.error(f"plan publisher: {type(e).__name__}: {e}",
                                throttle_duration_sec=10.0)

    def view(self, chunk, start_index: int) -> PlanView:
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

    def _publish_plan(self, chunk, start_index: int) -> None:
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

"""The `execute_instruction` action (xr1_msgs/action/ExecuteInstruction) of the policy node.

One goal runs at a time. A goal starts an episode exactly as an /instruction message does and
ends when:
- the task detector reports success (a `true` on `success_topic` received after the goal
  started: the latched verdict of a previous episode does not count);
- its time limit passes (the robot is paused: it holds where it is);
- the client cancels it (the robot holds);
- a newer goal or an /instruction message starts another episode (replaced);
- the node stops commanding: e-stop, deactivate, shutdown (aborted).
With no detector running the goal lasts until one of the others. A goal the node cannot run
(empty or oversized instruction, node not active) is accepted and at once ended with outcome
REJECTED and the reason, as Nav2 does: a bare rejection could not tell the client why.

The decision is `goal_outcome`, a pure function; `InstructionActionServer` is the ROS wiring.
The execute callback is a coroutine awaiting a future, so the node's single-threaded executor
never blocks on a running goal; a steady-clock timer checks the goal and sends feedback.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from builtin_interfaces.msg import Duration
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Bool
from xr1_msgs.action import ExecuteInstruction

from xr1_msgs_py.qos import LATCHED_QOS
from xr1_policy_node.runtime.modes import Mode, StatusSnapshot

Result = ExecuteInstruction.Result
ACTION_NAME = "execute_instruction"  # relative: moves with the node's namespace
CHECK_PERIOD_S = 0.1  # how often a running goal is checked (steady clock)
FEEDBACK_PERIOD_S = 0.5
# The detector is latched (transient local) and publishes on every change, as the sim's does.
DETECTOR_QOS = LATCHED_QOS


@dataclass
class GoalRun:
    """What the node knows about the goal it is running."""

    instruction: str
    episode_id: int  # the episode the goal started; another one means it was replaced
    started: float  # node clock [s]
    time_limit: float  # [s]; 0 = none
    chunks_at_start: int
    success_seen: bool = False  # a `true` from the detector arrived after `started`


def goal_outcome(run: GoalRun, now: float, snap: StatusSnapshot, cancel_requested: bool,
                 commanding: bool) -> tuple[int, str] | None:
    """(outcome, reason) once the goal is over, else None. First match wins: a cancel or a
    success seen in the same check as a timeout is reported as what the user did or got."""
    if cancel_requested:
        return Result.OUTCOME_CANCELED, "cancelled by the client; the robot holds"
    if snap.episode_id != run.episode_id:
        return Result.OUTCOME_REPLACED, (f"episode {run.episode_id} was replaced by episode "
                                         f"{snap.episode_id} ({snap.instruction!r})")
    if run.success_seen:
        return Result.OUTCOME_SUCCEEDED, "the task detector reported success"
    if snap.estop or snap.mode == Mode.ESTOP:
        return Result.OUTCOME_ABORTED, "e-stop engaged"
    if not commanding:
        return Result.OUTCOME_ABORTED, "the node stopped commanding (deactivated or shutting down)"
    if run.time_limit > 0 and now - run.started >= run.time_limit:
        return Result.OUTCOME_TIMED_OUT, f"time limit of {run.time_limit:g} s passed; the robot holds"
    return None


def to_duration(seconds: float) -> Duration:
    seconds = max(0.0, seconds)
    sec = int(seconds)
    return Duration(sec=sec, nanosec=min(999_999_999, int(round((seconds - sec) * 1e9))))


def from_duration(d: Duration) -> float:
    return d.sec + d.nanosec * 1e-9


class GoalHost(Protocol):
    """What runs the goals: PolicyNode's public methods, or a fleet's RobotChannel for one
    robot. Declared here, so that this module needs neither node file."""

    @property
    def commanding(self) -> bool: ...
    def now(self) -> float: ...
    def steady(self) -> float: ...
    def status_snapshot(self) -> StatusSnapshot | None: ...
    def start_goal_instruction(self, text: str) -> str: ...
    def pause_goal_instruction(self) -> None: ...
    def get_logger(self): ...


class InstructionActionServer:
    """The action server on `node` (the rclpy node that owns it: server, detector
    subscription, timer). `host` runs the goals (a GoalHost); default: the node itself."""

    def __init__(self, node: Node, success_topic: str, host: GoalHost | None = None,
                 action_name: str = ACTION_NAME) -> None:
        self._node = host if host is not None else node
        self._run: GoalRun | None = None
        self._handle = None  # the ServerGoalHandle of `_run`
        self._done: Future | None = None  # resolves `_handle`'s execute coroutine
        self._last_feedback = 0.0
        group = ReentrantCallbackGroup()
        self._server = ActionServer(
            node, ExecuteInstruction, action_name, execute_callback=self._execute,
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            cancel_callback=lambda _handle: CancelResponse.ACCEPT, callback_group=group)
        if success_topic:
            node.create_subscription(Bool, success_topic, self._on_success, DETECTOR_QOS,
                                     callback_group=group)
        # Steady clock: goals are checked (and time out) even when /clock stalls.
        node.create_timer(CHECK_PERIOD_S, self._check, callback_group=group,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def destroy(self) -> None:
        self._finish(Result.OUTCOME_ABORTED, "the node is shutting down")
        self._server.destroy()

    # ------------------------------------------------------------------ callbacks
    async def _execute(self, handle) -> ExecuteInstruction.Result:
        goal = handle.request
        # One goal at a time: a running one is replaced by this one.
        self._finish(Result.OUTCOME_REPLACED,
                     f"replaced by a newer goal ({goal.instruction.strip()!r})")
        now = self._node.now()
        error = self._node.start_goal_instruction(goal.instruction)
        if error:
            handle.abort()
            self._node.get_logger().warning(f"{ACTION_NAME} goal rejected: {error}")
            return Result(outcome=Result.OUTCOME_REJECTED, reason=error)
        snap = self._node.status_snapshot()
        self._run = GoalRun(goal.instruction.strip(), snap.episode_id, now,
                            from_duration(goal.time_limit), snap.chunks_received)
        self._handle, self._done = handle, Future()
        self._node.get_logger().info(f"{ACTION_NAME}: goal for episode {snap.episode_id} "
                                     f"{goal.instruction.strip()!r}")
        outcome, reason, run, chunks = await self._done
        result = Result(outcome=outcome, reason=reason,
                        elapsed=to_duration(self._node.now() - run.started), chunks=chunks)
        if outcome == Result.OUTCOME_SUCCEEDED:
            handle.succeed()
        elif outcome == Result.OUTCOME_CANCELED:
            handle.canceled()
        else:
            handle.abort()
        self._node.get_logger().info(f"{ACTION_NAME}: episode {run.episode_id} ended: {reason}")
        return result

    def _on_success(self, msg: Bool) -> None:
        if msg.data and self._run is not None:
            self._run.success_seen = True

    def _check(self) -> None:
        run, handle = self._run, self._handle
        if run is None:
            return
        snap = self._node.status_snapshot()
        if snap is None:  # cleaned up under the goal
            self._finish(Result.OUTCOME_ABORTED, "the node was cleaned up")
            return
        now = self._node.now()
        verdict = goal_outcome(run, now, snap, handle.is_cancel_requested,
                               self._node.commanding)
        if verdict is not None:
            if verdict[0] in (Result.OUTCOME_CANCELED, Result.OUTCOME_TIMED_OUT):
                self._node.pause_goal_instruction()  # the robot holds where it is
            self._finish(*verdict, snap=snap)
            return
        wall = self._node.steady()
        if wall - self._last_feedback >= FEEDBACK_PERIOD_S:
            self._last_feedback = wall
            handle.publish_feedback(ExecuteInstruction.Feedback(
                mode=int(snap.mode), mode_name=snap.mode.name,
                chunks=max(0, snap.chunks_received - run.chunks_at_start),
                elapsed=to_duration(now - run.started), faults=list(snap.faults)))

    def _finish(self, outcome: int, reason: str, snap: StatusSnapshot | None = None) -> None:
        """End the running goal (if any): its execute coroutine returns the result."""
        run, done = self._run, self._done
        if run is None or done is None or done.done():
            return
        snap = snap or self._node.status_snapshot()
        chunks = 0 if snap is None else max(0, snap.chunks_received - run.chunks_at_start)
        self._run = self._handle = self._done = None
        done.set_result((outcome, reason, run, chunks))

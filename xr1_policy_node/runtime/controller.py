"""The controller wires the stages of one role; one ``tick(now)`` per control period, never
blocking. Times are seconds on the node clock (sim time under use_sim_time). A chunk flows:

    combined   InferenceLoop (policy + IK in the worker) -> ChunkFlow -> ChunkScheduler -> CommandStage
    inference  InferenceLoop (policy only)               -> ChunkFlow -> ChunkScheduler (timing)
    executor   ChunkIntake (IK in the worker)            -> ChunkFlow -> ChunkScheduler -> CommandStage

Inputs arrive through ``on_*`` (ROS callbacks in the node, or tests): images, frames and joint
states go to the Inputs stage, instructions, e-stop and chunks are wired here; the FaultBook decides
what holds the robot and what clears it; the Episode is the instruction being run; the
StatusReport reads mode, faults and status from the stages. Chunks for /xr1/action_chunk
collect until ``take_published()``, for the node to send from its callback thread.
"""

from __future__ import annotations

from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.chunk_flow import ChunkFlow
from xr1_policy_node.runtime.chunk_intake import ChunkIntake
from xr1_policy_node.runtime.command_stage import Command, CommandStage
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.episode import Episode
from xr1_policy_node.runtime.faults import FaultBook
from xr1_policy_node.runtime.inference_loop import InferenceLoop
from xr1_policy_node.runtime.inputs import Inputs
from xr1_policy_node.runtime.instruction import InstructionError, validate_instruction
from xr1_policy_node.runtime.modes import Mode, StatusSnapshot
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import CAMERA_KEYS, FreshnessLimits, ObservationBuffer
from xr1_policy_node.runtime.protocols import ChunkSource, WorkerHandle
from xr1_policy_node.runtime.requests import RequestTracker
from xr1_policy_node.runtime.scheduler import ChunkScheduler
from xr1_policy_node.runtime.stats import LatencyTrace
from xr1_policy_node.runtime.status_report import StatusReport
from xr1_policy_node.runtime.tick_clock import TickClock


class Controller:
    def __init__(self, cfg: NodeConfig, motion: MotionStage, supervisor: WorkerHandle,
                 layout_version: str = "1") -> None:
        self.cfg = cfg
        self.motion = motion
        self.supervisor = supervisor
        self.drives = cfg.role != "inference"  # the inference role commands nothing
        limits = FreshnessLimits(cfg.camera_staleness_s, cfg.joint_state_staleness_s,
                                 cfg.camera_state_tolerance_s)
        cameras = () if cfg.role == "executor" else CAMERA_KEYS
        self.buffer = ObservationBuffer(motion.n_joints, (cfg.image_height, cfg.image_width),
                                        limits, camera_keys=cameras)
        self.scheduler = ChunkScheduler()
        self.book = FaultBook()
        self.requests = RequestTracker(supervisor)
        self.loop = self.intake = None
        if cfg.role == "executor":
            self.intake = ChunkIntake(self.requests, layout_version, motion.action_dim,
                                      cfg.latency_window)
        else:
            self.loop = InferenceLoop(cfg, self.requests, solve_ik=self.drives,
                                      layout_version=layout_version)
        self.source: ChunkSource = self.loop or self.intake  # where chunks come from
        self.episode = Episode(always_active=cfg.role == "executor")
        self.estop = False
        self.clock = TickClock(cfg.control_dt, cfg.latency_window)
        self.trace = LatencyTrace(cfg.latency_window)  # where the end-to-end latency goes
        self.command_stage = CommandStage(cfg, motion, self.scheduler, self.trace)
        self.report = StatusReport(self.buffer, self.book, self.scheduler, self.source,
                                   self.command_stage, motion, supervisor, self.trace, self.clock)
        self.flow = ChunkFlow(self.scheduler, self.command_stage, motion, self.book, self.trace,
                              drives=self.drives, publishes=self.loop is not None)
        inputs = Inputs(self.buffer, self.book, cfg.time_base)  # no controller state involved
        self.on_image, self.on_frames = inputs.on_image, inputs.on_frames
        self.on_joint_state, self.on_bad_input = inputs.on_joint_state, inputs.on_bad_input

    # ------------------------------------------------------------------ inputs
    def on_instruction(self, payload: bytes, now: float) -> str:
        """Validate and apply an instruction; returns what happened (for the log)."""
        try:
            text = validate_instruction(payload, self.cfg.max_instruction_bytes)
        except InstructionError as e:
            self.book.event(e.code, str(e), now)
            return f"rejected: {e}"
        self.flow.drop()
        self.requests.abandon()  # a result of the old episode is ignored
        if not text:
            self.episode.pause()
            return "paused (empty instruction)"
        self.book.clear_model_faults()  # a new instruction is a new try
        self.episode.begin(text, now)
        # A sim reset (or a robot moved between episodes) moves the robot without a gap in
        # joint_states: check where it is on the first state that arrives from now on.
        self.command_stage.resync_after(now)
        return f"episode {self.episode.id}: {text!r}"

    def on_estop(self, engaged: bool, now: float) -> Command | None:
        """Latch / release; an engaged stop returns the hold command to publish at once."""
        if not engaged:
            self.estop = False
            return None
        first = not self.estop
        self.estop = True
        self.flow.drop()
        self.requests.abandon()
        if not self.drives or not self.command_stage.seeded:
            return None  # the next tick holds where the robot is measured to be
        return self.command_stage.stop_now(now, first)

    def on_chunk(self, chunk: Chunk, now: float) -> None:
        """Executor role: a chunk from /xr1/action_chunk (solved by the worker, then spliced)."""
        if self.intake is not None:
            why = self.intake.offer(chunk, self.episode.start, now)
            if why:
                self.book.event("bad_chunk", why, now)

    def take_published(self) -> list[Chunk]:
        """The chunks accepted since the last call, for /xr1/action_chunk."""
        return self.flow.take_published()

    def apply_config(self, cfg: NodeConfig) -> None:
        """Live parameters (dry_run, degrade_policy, trigger_remaining, max_prefix_steps,
        min_chunk_clock_scale), between two ticks; the stages read them from here on."""
        self.cfg = self.command_stage.cfg = cfg
        if self.loop is not None:
            self.loop.cfg = cfg

    def reset_faults(self, now: float) -> list[str]:
        """~/reset_faults: clear the latched model faults, so the next tick retries inference.
        Returns what was cleared (the rules: runtime/faults.py)."""
        return self.book.clear_model_faults()

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float) -> Command | None:
        steps, jumped_from = self.clock.advance(now)
        if jumped_from is not None:
            self._time_jump(jumped_from, now)
        self.scheduler.tick(now)
        self._take(self.supervisor.poll(), now)
        self.on_frames(self.supervisor.take_camera_events(), now)
        self.book.follow_worker(self.supervisor.fault, self.supervisor.detail)
        if self.requests.in_flight is None:
            self.scheduler.unfreeze()  # the clock waits only for a request in flight
        if not self.drives:  # the inference role: chunk timing and requests only
            mode = self.mode(now)
            if mode == Mode.IDLE or self.book.holding:
                self.flow.drop()
            elif mode in (Mode.WAITING, Mode.RUNNING, Mode.DEGRADED):
                self._trigger(now)
            return None
        if self.command_stage.follow_state(self.buffer, now):
            self.flow.drop()  # re-seeded: the robot is not where the chunk assumed
        if not self.command_stage.seeded:
            return None
        mode = self.mode(now)
        if mode == Mode.ESTOP:
            return self.command_stage.estop_hold(now)
        if mode in (Mode.HOLDING, Mode.IDLE) or self.episode.stopping:
            if mode != Mode.HOLDING or self.book.holding:
                self.flow.drop()
            # Held for stale inputs only: the chunk stays; on recovery it resumes at the
            # action its timestamps say is due (the ones that passed are skipped).
            cmd = self.command_stage.hold(now, steps)
            if self.episode.stopping and self.command_stage.at_rest():
                self.episode.came_to_rest()
            return cmd
        self._trigger(now)
        return self.command_stage.run(now, steps)

    # ------------------------------------------------------------------ chunks
    def _trigger(self, now: float) -> None:
        warm_q = self.motion.warm_q() if self.drives else None  # IK starts where we command
        self.source.trigger(self.buffer, self.scheduler, self.episode, warm_q, now)

    def _take(self, res, now: float) -> None:
        taken = self.source.take(res, now, self.episode.id)
        wanted = not (self.estop or not self.episode.active or self.book.holding)
        self.flow.take(taken, wanted, self.source.scale, now)

    def _time_jump(self, old: float, now: float) -> None:
        self.book.forget_events()  # their deadlines are on the old time line
        self.book.event("time_jump", f"clock went back from {old:.3f} to {now:.3f} s", now)
        self.buffer.clear()
        self.scheduler.reset()
        self.requests.abandon()
        self.source.forget()
        self.episode.time_jumped(now)
        self.command_stage.void()  # nothing is commanded until a state of the new time line

    # ------------------------------------------------------------------ mode & status
    def mode(self, now: float) -> Mode:
        return self.report.mode(now, self.estop, self.episode.active)

    def faults(self, now: float) -> list[str]:
        return self.report.faults(now, self.estop)

    def status(self, now: float) -> StatusSnapshot:
        return self.report.snapshot(now, self.cfg, self.episode, self.estop)

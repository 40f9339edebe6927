"""The controller wires the stages of one role; one ``tick(now)`` per control period, never
blocking. Times are seconds on the node clock (sim time under use_sim_time).

    combined   InferenceLoop (policy + IK in the worker) -> ChunkScheduler -> Executor
    inference  InferenceLoop (policy only)               -> ChunkScheduler (timing, prefix)
    executor   ChunkIntake (IK in the worker)            -> ChunkScheduler -> Executor

Inputs arrive through ``on_*`` (ROS callbacks in the node, or tests); the FaultBook decides
what holds the robot and what clears it. Chunks for /xr1/action_chunk collect in
``published_chunks`` for the node to send from its executor thread.
"""

from __future__ import annotations

import math
import time

import numpy as np

from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.chunk_intake import ChunkIntake
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.executor import Command, Executor
from xr1_policy_node.runtime.faults import FaultBook
from xr1_policy_node.runtime.inference_loop import InferenceLoop, Taken
from xr1_policy_node.runtime.instruction import InstructionError, validate_instruction
from xr1_policy_node.runtime.modes import Mode, StatusSnapshot
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import CAMERA_KEYS, FreshnessLimits, ObservationBuffer
from xr1_policy_node.runtime.requests import RequestTracker
from xr1_policy_node.runtime.scheduler import ChunkScheduler
from xr1_policy_node.runtime.stats import LatencyTrace, LatencyWindow
from xr1_policy_node.runtime.supervisor import WorkerSupervisor

TIME_JUMP_S = 0.5  # the clock going back by more than this = a restarted simulator
MAX_CATCH_UP = 5  # most control periods one tick advances the motion by


class Controller:
    def __init__(self, cfg: NodeConfig, motion: MotionStage, supervisor: WorkerSupervisor,
                 layout_version: str = "1") -> None:
        self.cfg = cfg
        self.motion = motion
        self.worker = supervisor
        self.role = cfg.role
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
            self.intake = ChunkIntake(self.requests, layout_version, motion.action_dim)
        else:
            self.loop = InferenceLoop(cfg, self.requests, solve_ik=self.drives)
        # Episode.
        self.instruction = ""
        self.episode_id = 0
        self.active = cfg.role == "executor"  # the executor runs whatever chunks arrive
        self._episode_start = -math.inf
        self._stopping = False  # smooth stop before a new episode starts
        self.estop = False
        self._last_now: float | None = None
        self.published_chunks: list[Chunk] = []  # for the node to publish, then clear
        # Statistics.
        w = cfg.latency_window
        self.lat_obs_chunk = LatencyWindow(w)  # executor: chunk stamp -> solved here
        self.period = LatencyWindow(max(w, 1000))
        self._last_tick_wall: float | None = None
        self.trace = LatencyTrace(w)  # where the end-to-end latency goes, stage by stage
        self.executor = Executor(cfg, motion, self.scheduler, self.trace)
        self._waiting_for_rest: Chunk | None = None  # taken, its plan short of the due step

    # ------------------------------------------------------------------ inputs
    def on_image(self, key: str, image: np.ndarray, stamp: float, now: float) -> None:
        if key in self.buffer.camera_keys:
            try:
                self.buffer.put_image(key, image, stamp, now)
            except ValueError as e:
                self.book.event(f"bad_image:{key}", str(e), now)

    def on_joint_state(self, q: np.ndarray, stamp: float, now: float) -> None:
        try:
            self.buffer.put_joint_state(q, stamp, now)
        except ValueError as e:
            self.book.event("bad_joint_state", str(e), now)

    def on_bad_input(self, source: str, code: str, detail: str, now: float) -> None:
        """A message that could not even be converted (wrong encoding, missing joints, ...)."""
        self.buffer.reject(source, code)
        self.book.event(code, detail, now)

    def on_instruction(self, payload: bytes, now: float) -> str:
        """Validate and apply an instruction; returns what happened (for the log)."""
        try:
            text = validate_instruction(payload, self.cfg.max_instruction_bytes)
        except InstructionError as e:
            self.book.event(e.code, str(e), now)
            return f"rejected: {e}"
        self._drop_chunk()
        self.requests.abandon()  # a result of the old episode is ignored
        if not text:
            self.active = False
            self.instruction = ""
            self._stopping = True
            return "paused (empty instruction)"
        self.instruction = text
        self.book.clear_model_faults()  # a new instruction is a new try
        self.episode_id += 1
        self.active = True
        self._stopping = True
        self._episode_start = now
        # A sim reset (or a robot moved between episodes) moves the robot without a gap in
        # joint_states: check where it is on the first state that arrives from now on.
        self.executor.resync_after(now)
        return f"episode {self.episode_id}: {text!r}"

    def on_estop(self, engaged: bool, now: float) -> Command | None:
        """Latch / release; an engaged stop returns the hold command to publish at once."""
        if not engaged:
            self.estop = False
            return None
        first = not self.estop
        self.estop = True
        self._drop_chunk()
        self.requests.abandon()
        if not self.drives or not self.executor.seeded:
            return None  # the next tick holds where the robot is measured to be
        return self.executor.stop_now(now, first)

    def on_chunk(self, chunk: Chunk, now: float) -> None:
        """Executor role: a chunk from /xr1/action_chunk (solved by the worker, then spliced)."""
        if self.intake is None:
            return
        why = self.intake.offer(chunk, self._episode_start, now)
        if why:
            self.book.event("bad_chunk", why, now)

    @property
    def commands_published(self) -> int:
        return self.executor.commands_published

    def apply_config(self, cfg: NodeConfig) -> None:
        """Live parameters (dry_run, degrade_policy, trigger_remaining, max_prefix_steps,
        min_chunk_clock_scale), between two ticks; the stages read them from here on."""
        self.cfg = self.executor.cfg = cfg
        if self.loop is not None:
            self.loop.cfg = cfg

    def reset_faults(self, now: float) -> list[str]:
        """~/reset_faults: clear the latched model faults, so the next tick retries inference.
        Returns what was cleared (the rules: runtime/faults.py)."""
        return self.book.clear_model_faults()

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float) -> Command | None:
        self._time_tick()
        steps = self._catch_up(now)
        self.scheduler.tick(now)
        self._take(self.worker.poll(), now)
        self.book.follow_worker(self.worker.fault, self.worker.detail)
        if self.requests.in_flight is None:
            self.scheduler.unfreeze()  # the clock waits only for a request in flight
        if not self.drives:  # the inference role: chunk timing and requests only
            mode = self.mode(now)
            if mode == Mode.IDLE or self.book.holding:
                self._drop_chunk()
            elif mode in (Mode.WAITING, Mode.RUNNING, Mode.DEGRADED):
                self._trigger(now)
            return None
        if self.executor.follow_state(self.buffer, now):
            self._drop_chunk()  # re-seeded: the robot is not where the chunk assumed
        if not self.executor.seeded:
            return None
        mode = self.mode(now)
        if mode == Mode.ESTOP:
            return self.executor.estop_hold(now)
        if mode in (Mode.HOLDING, Mode.IDLE) or self._stopping:
            if mode != Mode.HOLDING or self.book.holding:
                self._drop_chunk()
            # Held for stale inputs only: the chunk stays; on recovery it resumes at the
            # action its timestamps say is due (the ones that passed are skipped).
            cmd = self.executor.hold(now, steps)
            if self._stopping and self.executor.at_rest():
                self._stopping = False
            return cmd
        self._trigger(now)
        return self.executor.run(now, steps)

    def _time_tick(self) -> None:
        wall = time.perf_counter()
        if self._last_tick_wall is not None:
            self.period.add(wall - self._last_tick_wall)
        self._last_tick_wall = wall

    def _catch_up(self, now: float) -> int:
        """Control periods to advance: ticks the node clock skipped (a sim /clock that came in
        bunches) are caught up, so trajectories keep their timing on the node clock."""
        steps = 1
        if self._last_now is not None:
            if now < self._last_now - TIME_JUMP_S:
                self._time_jump(now)
            else:
                steps = int(min(MAX_CATCH_UP, max(1, round((now - self._last_now)
                                                             / self.cfg.control_dt))))
        self._last_now = now
        return steps

    # ------------------------------------------------------------------ chunks
    def _trigger(self, now: float) -> None:
        warm_q = self.motion.warm_q() if self.drives else None  # IK starts where we command
        if self.intake is not None:
            if self.intake.due():
                self.intake.request(warm_q, now)
            return
        if not self.loop.due(self.scheduler):
            return
        snap = self.buffer.snapshot(now)
        if snap is not None:
            self.loop.request(snap, self.scheduler, self.episode_id, self.instruction,
                              snap.q if warm_q is None else warm_q, now)

    def _take(self, res, now: float) -> None:
        taken: Taken = (self.intake.take(res, now) if self.intake is not None
                        else self.loop.take(res, now, self.episode_id))
        if taken.error:
            self.book.latch(taken.error, taken.detail)
            self._drop_chunk()
            return
        if taken.dropped:
            self.scheduler.count_dropped()
        if taken.rest is not None:
            self._complete_plan(taken.rest_of, taken.rest, now)
            return
        if taken.chunk is None:
            return
        self.book.clear_model_faults()  # a good answer: the model works again
        chunk = taken.chunk
        if self.intake is not None:
            self.lat_obs_chunk.add(now - chunk.stamp)
        self.scheduler.set_clock_scale(self.loop.scale if self.loop else 1.0)
        if self.estop or not self.active or self.book.holding:
            self.scheduler.count_dropped()
            return
        if (chunk.planned and chunk.planned_steps < chunk.horizon
                and self.scheduler.due_index(chunk) >= chunk.planned_steps - 1):
            # Its plan does not reach the step due now: wait for the rest (the motion runs on
            # the current chunk meanwhile), then splice it in.
            self._waiting_for_rest = chunk
            return
        self._accept(chunk, now)

    def _complete_plan(self, chunk_id: int, rest, now: float) -> None:
        if self.scheduler.complete_plan(chunk_id, rest.positions, rest.clamps):
            self.motion.count_clamps(rest.clamps)  # the accepted part's were counted already
            return
        waiting, self._waiting_for_rest = self._waiting_for_rest, None
        if waiting is not None and waiting.chunk_id == chunk_id:
            if self.estop or not self.active or self.book.holding:
                self.scheduler.count_dropped()
                return
            self._accept(waiting.with_rest(rest.positions, rest.clamps), now)

    def _accept(self, chunk: Chunk, now: float) -> None:
        if self.scheduler.accept(chunk, now):
            for stage, seconds in chunk.trace.items():
                self.trace.add(stage, seconds)
            if self.drives:
                self.executor.accepted(chunk)
            if self.loop is not None:
                self.published_chunks.append(chunk)

    def _drop_chunk(self) -> None:
        self.scheduler.drop()
        self.executor.forget_chunk()
        self._waiting_for_rest = None

    def _time_jump(self, now: float) -> None:
        old = self._last_now
        self.book.forget_events()  # their deadlines are on the old time line
        self.book.event("time_jump", f"clock went back from {old:.3f} to {now:.3f} s", now)
        self.buffer.clear()
        self.scheduler.reset()
        self.requests.abandon()
        if self.intake is not None:
            self.intake.forget()
        self._episode_start = min(self._episode_start, now)
        self.executor.void()  # nothing is commanded until a state of the new time line

    # ------------------------------------------------------------------ mode & status
    def hold_faults(self, now: float) -> list[str]:
        return [f for f in self.buffer.faults(now) if f.startswith("stale:")] + self.book.latched()

    def mode(self, now: float) -> Mode:
        if self.estop:
            return Mode.ESTOP
        if self.hold_faults(now):
            return Mode.HOLDING
        if not self.active:
            return Mode.IDLE
        if self.scheduler.chunk is None:
            return Mode.WAITING
        if self.scheduler.frozen() or (self.loop and (self.loop.scale < 1.0
                                                      or self.loop.over_budget)):
            return Mode.DEGRADED
        return Mode.RUNNING

    def faults(self, now: float) -> list[str]:
        out = list(self.buffer.faults(now)) + self.book.latched() + self.book.events(now)
        if self.loop is not None and self.loop.over_budget:
            out.append("latency_over_budget")
        if self.estop:
            out.append("estop")
        return sorted(set(out))

    def status(self, now: float) -> StatusSnapshot:
        s, loop = self.scheduler, self.loop
        ch = s.chunk
        nan = LatencyWindow(1)  # no samples: NaN percentiles
        pre, inf = (loop.lat_pre, loop.lat_inf) if loop else (nan, nan)
        obs_chunk = loop.lat_obs_chunk if loop else self.lat_obs_chunk
        dropped = s.chunks_dropped + (self.intake.dropped if self.intake else 0)
        return StatusSnapshot(
            stamp=now, mode=self.mode(now), instruction=self.instruction,
            episode_id=self.episode_id, dry_run=self.cfg.dry_run, estop=self.estop,
            chunk_id=ch.chunk_id if ch else 0, chunk_step=max(0, s.index()) if ch else 0,
            chunks_received=self.intake.received if self.intake else loop.answers,
            chunks_dropped=dropped, actions_dropped=s.actions_dropped,
            commands_published=self.commands_published,
            clamps_total=self.motion.clamps_total,
            preprocess_latency_p50=pre.percentile(50), preprocess_latency_p99=pre.percentile(99),
            inference_latency_p50=inf.percentile(50), inference_latency_p99=inf.percentile(99),
            end_to_end_latency_p50=self.executor.lat_e2e.percentile(50),
            end_to_end_latency_p99=self.executor.lat_e2e.percentile(99),
            faults=tuple(self.faults(now)), chunk_clock_scale=loop.scale if loop else 1.0,
            control_period_p50=self.period.percentile(50),
            control_period_p99=self.period.percentile(99),
            control_period_max=self.period.percentile(100),
            obs_to_chunk_p50=obs_chunk.percentile(50), obs_to_chunk_p99=obs_chunk.percentile(99),
            worker_state=self.worker.state, worker_restarts=self.worker.restarts,
            fault_details=self.book.details(), latency_stages=self.trace.percentiles(),
            counters={**self.motion.counters(),
                      **{f"rejected.{k}": v for k, v in self.buffer.rejected_by_code.items()}})

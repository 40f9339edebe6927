"""The executor's brain: one ``tick(now)`` per control period, never blocking.

Inputs arrive through ``on_*`` methods (from ROS callbacks in the node, or directly in tests);
``tick`` polls the worker (non-blocking), decides the mode, triggers inference XR-0 style,
splices arriving chunks, advances the smoother and runs the safety guard. Times are seconds on
the node clock (sim time under use_sim_time).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.instruction import InstructionError, validate_instruction
from xr1_policy_node.runtime.jobs import InferRequest, JobResult, SolveRequest
from xr1_policy_node.runtime.modes import Mode, StatusSnapshot
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import CAMERA_KEYS, FreshnessLimits, ObservationBuffer
from xr1_policy_node.runtime.scheduler import ChunkScheduler, PlannedChunk
from xr1_policy_node.runtime.stats import LatencyWindow
from xr1_policy_node.runtime.supervisor import WorkerSupervisor

# Faults that stop execution until they clear (the robot holds).
_MODEL_FAULTS = ("model_nan", "model_error", "ik_error", "ik_nan", "chunk_nan")
_WORKER_FAULTS = ("checkpoint_load_failed", "worker_dead", "inference_timeout",
                  "worker_start_timeout")
EVENT_SHOW_S = 5.0  # how long a one-off fault (bad message) stays in the status
TIME_JUMP_S = 0.5  # the clock going back by more than this = a restarted simulator
RESYNC_DISTANCE = 0.1  # rad or m between measured and commanded: the robot was reset
MAX_CATCH_UP = 5  # most control periods one tick advances the motion by


@dataclass(frozen=True)
class Command:
    stamp: float
    positions: np.ndarray  # (n,) robot joint order; base entries are not commanded
    velocities: np.ndarray  # (n,)
    base_twist: np.ndarray  # (3,) vx, vy, wz in the base frame
    hold: bool  # a stop / hold command (e-stop, fault, idle)


@dataclass(frozen=True)
class ExternalChunk:
    """A chunk received over /xr1/action_chunk (executor role), reference in joint order."""

    actions: np.ndarray
    stamp: float
    chunk_id: int
    episode_id: int
    step_dt: float
    reference_q: np.ndarray
    prefix_length: int
    source: str
    inference_latency: float
    layout_version: str


class Controller:
    def __init__(self, cfg: NodeConfig, motion: MotionStage, supervisor: WorkerSupervisor,
                 layout_version: str = "1") -> None:
        self.cfg = cfg
        self.motion = motion
        self.worker = supervisor
        self.layout_version = layout_version
        self.executor_only = cfg.role == "executor"
        limits = FreshnessLimits(cfg.camera_staleness_s, cfg.joint_state_staleness_s,
                                 cfg.camera_state_tolerance_s)
        self.buffer = ObservationBuffer(motion.n_joints, (cfg.image_height, cfg.image_width),
                                        limits, camera_keys=() if self.executor_only
                                        else CAMERA_KEYS)
        self.scheduler = ChunkScheduler()
        # Episode.
        self.instruction = ""
        self.episode_id = 0
        self.active = self.executor_only  # the executor runs whatever chunks arrive
        self._episode_start = -math.inf
        self._stopping = False  # smooth stop before a new episode starts
        # E-stop and faults.
        self.estop = False
        self._latched: dict[str, str] = {}  # fault -> detail, cleared by recovery
        self._events: dict[str, float] = {}  # one-off faults -> shown until
        self._details: dict[str, str] = {}
        self._resync = True
        self._resync_after = -math.inf  # only a joint state received after this counts
        self._last_now: float | None = None
        # Inference bookkeeping.
        self._next_request = 1
        self._inflight: tuple[int, int, float] | None = None  # (request, episode, image stamp)
        self._pending_chunk: ExternalChunk | None = None
        self._external: ExternalChunk | None = None  # the chunk being solved (executor)
        self._worker_generation = supervisor.generation
        self._last_chunk_id: int | None = None
        self.chunk_seq = 0
        self.chunks_received = 0
        self.scale = 1.0
        self.latency_over_budget = False
        self.published_chunks: list[PlannedChunk] = []  # for the node to publish, then clear
        # Statistics.
        w = cfg.latency_window
        self.lat_pre, self.lat_inf = LatencyWindow(w), LatencyWindow(w)
        self.lat_obs_chunk, self.lat_e2e = LatencyWindow(w), LatencyWindow(w)
        self.period = LatencyWindow(max(w, 1000))
        self._last_tick_wall: float | None = None
        self._e2e_from: float | None = None
        self.commands_published = 0
        self.last_command: Command | None = None

    # ------------------------------------------------------------------ inputs
    def on_image(self, key: str, image: np.ndarray, stamp: float, now: float) -> None:
        if key in self.buffer.camera_keys:
            try:
                self.buffer.put_image(key, image, stamp, now)
            except ValueError as e:
                self._event(f"bad_image:{key}", str(e), now)

    def on_joint_state(self, q: np.ndarray, stamp: float, now: float) -> None:
        try:
            self.buffer.put_joint_state(q, stamp, now)
        except ValueError as e:
            self._event("bad_joint_state", str(e), now)

    def on_bad_input(self, source: str, code: str, detail: str, now: float) -> None:
        """A message that could not even be converted (wrong encoding, missing joints, ...)."""
        self.buffer.reject(source, code)
        self._event(code, detail, now)

    def on_instruction(self, payload: bytes, now: float) -> str:
        """Validate and apply an instruction; returns what happened (for the log)."""
        try:
            text = validate_instruction(payload, self.cfg.max_instruction_bytes)
        except InstructionError as e:
            self._event(e.code, str(e), now)
            return f"rejected: {e}"
        self._drop_chunk()
        self._inflight = None  # a result of the old episode is ignored
        if not text:
            self.active = False
            self.instruction = ""
            self._stopping = True
            return "paused (empty instruction)"
        self.instruction = text
        self.reset_faults(now)  # a new instruction is a new try: model faults clear
        self.episode_id += 1
        self.active = True
        self._stopping = True
        self._episode_start = now
        # A sim reset (or a robot moved between episodes) moves the robot without a gap in
        # joint_states: check where it is on the first state that arrives from now on.
        self._resync, self._resync_after = True, now
        return f"episode {self.episode_id}: {text!r}"

    def on_estop(self, engaged: bool, now: float) -> Command | None:
        """Latch / release; an engaged stop returns the hold command to publish at once."""
        if engaged:
            first = not self.estop
            self.estop = True
            self._drop_chunk()
            self._inflight = None
            if not self.motion.seeded:
                return None  # the next tick holds where the robot is measured to be
            if first:
                self.motion.freeze()
            return self._emit(now, self.motion.hold_command(), hold=True)
        self.estop = False
        return None

    def on_chunk(self, chunk: ExternalChunk, now: float) -> None:
        """Executor role: a chunk from /xr1/action_chunk (solved by the worker, then spliced)."""
        self.chunks_received += 1
        if chunk.layout_version != self.layout_version or (
                chunk.actions.shape[1] != self.motion.action_dim):
            self._event("bad_chunk", f"layout {chunk.layout_version!r} / dim "
                        f"{chunk.actions.shape[1]} does not match {self.layout_version!r} / "
                        f"{self.motion.action_dim}", now)
            self.scheduler.chunks_dropped += 1
            return
        if chunk.stamp < self._episode_start:
            self.scheduler.chunks_dropped += 1  # computed before the current instruction
            return
        if self._last_chunk_id is not None and chunk.chunk_id > self._last_chunk_id + 1:
            self.scheduler.chunks_dropped += chunk.chunk_id - self._last_chunk_id - 1
        self._last_chunk_id = chunk.chunk_id
        if self._pending_chunk is not None:
            self.scheduler.chunks_dropped += 1  # superseded before it could be solved
        self._pending_chunk = chunk

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float) -> Command | None:
        wall = time.perf_counter()
        if self._last_tick_wall is not None:
            self.period.add(wall - self._last_tick_wall)
        self._last_tick_wall = wall
        # Ticks the node clock skipped (a sim /clock that came in bunches): the motion catches
        # up so that trajectories keep their timing on the node clock.
        steps = 1
        if self._last_now is not None:
            if now < self._last_now - TIME_JUMP_S:
                self._time_jump(now)
            else:
                steps = int(min(MAX_CATCH_UP, max(1, round((now - self._last_now)
                                                             / self.cfg.control_dt))))
        self._last_now = now
        self.scheduler.tick(now)
        self._handle(self.worker.poll(), now)
        self._update_worker_fault()
        if self.worker.generation != self._worker_generation:
            # The worker died or hung with our request: it will never answer.
            self._worker_generation = self.worker.generation
            self._inflight = None
            self.scheduler.freeze_at = None

        if not self.buffer.state_fresh(now):
            self._resync, self._resync_after = True, -math.inf
        elif self._resync and self.buffer.state_received() >= self._resync_after:
            # First state, the state back after a gap, or the first state of a new episode.
            # If the robot is no longer where we commanded it (restarted robot, a sim reset,
            # moved by hand), take the measured posture as the command: holding the old one
            # would drive it back there. After a mere delivery gap keep the smooth motion.
            q = self.buffer.latest_q()
            if not self.motion.seeded or self.motion.distance(q) > RESYNC_DISTANCE:
                self._drop_chunk()
                self.motion.seed(q)
            self._resync = False
        if not self.motion.seeded:
            return None

        mode = self.mode(now)
        if mode == Mode.ESTOP:
            return self._emit(now, self.motion.hold_command(), hold=True)
        if mode in (Mode.HOLDING, Mode.IDLE) or self._stopping:
            if mode != Mode.HOLDING or self._latched:
                self._drop_chunk()
            # Held for stale inputs only: the chunk stays; on recovery it resumes at the
            # action its timestamps say is due (the ones that passed are skipped).
            self.motion.stop()
            out = self.motion.update(steps)
            if self._stopping and self.motion.at_rest():
                self._stopping = False
            return self._emit(now, out, hold=True)
        self._trigger(now)
        was_frozen = self.scheduler.frozen()
        wp = self.scheduler.next_waypoint()
        if wp is not None:
            self.motion.set_waypoint(wp)
        elif self.scheduler.frozen() and not was_frozen:
            self.motion.set_waypoint(self.scheduler.stop_waypoint())
        if self.scheduler.remaining() == 0:
            self.motion.stop_base()  # out of actions: the base must not keep driving
        out = self.motion.update(steps)
        cmd = self._emit(now, out, hold=False)
        if self._e2e_from is not None and wp is not None:
            self.lat_e2e.add(now - self._e2e_from)
            self._e2e_from = None
        return cmd

    def _emit(self, now: float, out, hold: bool) -> Command:
        cmd = Command(now, out.positions, out.velocities,
                      np.zeros(3) if hold else out.base_twist, hold)
        self.last_command = cmd
        if not self.cfg.dry_run:
            self.commands_published += 1
        return cmd

    # ------------------------------------------------------------------ mode & faults
    def hold_faults(self, now: float) -> list[str]:
        faults = [f for f in self.buffer.faults(now) if f.startswith("stale:")]
        faults += list(self._latched)
        return faults

    def mode(self, now: float) -> Mode:
        if self.estop:
            return Mode.ESTOP
        if self.hold_faults(now):
            return Mode.HOLDING
        if not self.active:
            return Mode.IDLE
        if self.scheduler.chunk is None:
            return Mode.WAITING
        if self.scale < 1.0 or self.scheduler.frozen() or self.latency_over_budget:
            return Mode.DEGRADED
        return Mode.RUNNING

    def faults(self, now: float) -> list[str]:
        out = list(self.buffer.faults(now)) + list(self._latched)
        out += [c for c, until in self._events.items() if until >= now]
        if self.latency_over_budget:
            out.append("latency_over_budget")
        if self.estop:
            out.append("estop")
        return sorted(set(out))

    def reset_faults(self, now: float) -> list[str]:
        """Clear the latched model faults (NaN or error from the policy, IK failures), so the
        next tick retries inference. Worker faults follow the worker; stale inputs clear when
        data returns; the e-stop only by its release. Returns what was cleared."""
        cleared = [code for code in _MODEL_FAULTS if code in self._latched]
        for code in cleared:
            self._latched.pop(code)
        return cleared

    def _event(self, code: str, detail: str, now: float) -> None:
        self._events[code] = now + EVENT_SHOW_S
        self._details[code] = detail

    def _latch(self, code: str, detail: str) -> None:
        self._latched[code] = detail
        self._details[code] = detail

    def _update_worker_fault(self) -> None:
        for code in _WORKER_FAULTS:
            self._latched.pop(code, None)
        if self.worker.fault:
            self._latch(self.worker.fault, self.worker.detail)

    def _time_jump(self, now: float) -> None:
        old = self._last_now
        self._events.clear()  # their deadlines are on the old time line
        self._event("time_jump", f"clock went back from {old:.3f} to {now:.3f} s", now)
        self.buffer.clear()
        self.scheduler.reset()
        self._inflight = None
        self._pending_chunk = None
        self._episode_start = min(self._episode_start, now)
        self._resync, self._resync_after = True, -math.inf
        # The last command is void (a restarted sim or robot may be anywhere): command nothing
        # until a measured state from the new time line seeds the motion, as at start-up.
        self.motion.unseed()

    def _drop_chunk(self) -> None:
        if self.scheduler.chunk is not None:
            self.scheduler.drop()
        self.scheduler.freeze_at = None
        self._e2e_from = None

    # ------------------------------------------------------------------ inference
    def prefix_budget(self) -> int:
        """Trained prefix budget: the config's, capped by the checkpoint's own max_prefix."""
        w = self.worker.worker
        trained = w.info.get("max_prefix") if w is not None else None
        return min(self.cfg.max_prefix_steps, trained or self.cfg.max_prefix_steps)

    def _prefix_steps(self, step_dt: float) -> int:
        est = self.lat_obs_chunk.recent_max(3)
        budget = self.prefix_budget()
        if budget == 0:
            return 0  # prefix conditioning off
        if not math.isfinite(est):
            return budget
        return max(1, min(budget, math.ceil(est * self.scale / step_dt - 1e-6)))

    def _trigger(self, now: float) -> None:
        w = self.worker
        if not w.can_submit() or self._inflight is not None:
            return
        if self.executor_only:
            ch = self._pending_chunk
            if ch is None:
                return
            self._pending_chunk = None
            req = SolveRequest(self._new_id(), ch.episode_id, ch.stamp, ch.actions,
                               ch.reference_q, self.motion.warm_q())
            if w.submit(req):
                self._inflight = (req.request_id, ch.episode_id, ch.stamp)
                self._external = ch
            return
        chunk = self.scheduler.chunk
        if chunk is not None and self.scheduler.remaining() >= self.cfg.trigger_remaining:
            return
        snap = self.buffer.snapshot(now)
        if snap is None:
            return
        prefix = prefix_ref = None
        freeze = None
        steps = 0 if chunk is None else self._prefix_steps(chunk.step_dt)
        if steps > 0:
            prefix, prefix_ref, _, freeze = self.scheduler.committed(snap.stamp, steps)
        req = InferRequest(self._new_id(), self.episode_id, snap.stamp, snap.q, snap.images,
                           self.instruction, self.motion.warm_q(), prefix, prefix_ref)
        if w.submit(req):
            self._inflight = (req.request_id, self.episode_id, min(snap.image_stamps.values()))
            self.scheduler.freeze_at = freeze

    def _new_id(self) -> int:
        self._next_request += 1
        return self._next_request - 1

    def _handle(self, res: JobResult | None, now: float) -> None:
        if res is None or self._inflight is None or res.request_id != self._inflight[0]:
            return  # nothing, or the answer to an abandoned request
        _, episode, image_stamp = self._inflight
        self._inflight = None
        self.scheduler.freeze_at = None
        if not self.executor_only:
            self.chunks_received += 1
        if res.error:
            self._latch(res.error, res.detail)
            self._drop_chunk()
            return
        for code in _MODEL_FAULTS:
            self._latched.pop(code, None)
        if "preprocess" in res.timings:
            self.lat_pre.add(res.timings["preprocess"])
        if "inference" in res.timings:
            self.lat_inf.add(res.timings["inference"])
        if not self.executor_only and episode != self.episode_id:
            self.scheduler.chunks_dropped += 1
            return
        step_dt = self._external.step_dt if self.executor_only else self.cfg.step_dt
        latency = now - res.stamp
        self.lat_obs_chunk.add(latency)
        self._update_degradation(step_dt)
        ext = self._external if self.executor_only else None
        self.chunk_seq += 1
        planned = PlannedChunk(
            chunk_id=ext.chunk_id if ext else self.chunk_seq, episode_id=episode,
            stamp=res.stamp, step_dt=step_dt, positions=res.positions,
            base_twist=res.base_twist, actions=res.actions, reference_q=res.reference_q,
            prefix_length=res.prefix_length, clamps=res.clamps,
            source=ext.source if ext else getattr(self.worker.worker, "source", ""),
            inference_latency=ext.inference_latency if ext else latency,
            image_stamp=image_stamp)
        if self.estop or not self.active or bool(self._latched):
            self.scheduler.chunks_dropped += 1
            return
        if self.scheduler.accept(planned, now):
            self.motion.clamps_total += planned.clamps
            self._e2e_from = image_stamp
            if not self.executor_only:
                self.published_chunks.append(planned)

    def _update_degradation(self, step_dt: float) -> None:
        est = self.lat_obs_chunk.recent_max(3)
        # Without a prefix the new chunk is due before the current one runs out.
        budget = (self.prefix_budget() or self.cfg.trigger_remaining) * step_dt
        self.latency_over_budget = math.isfinite(est) and est > budget
        if self.executor_only or not self.latency_over_budget:
            self.scale = 1.0
        elif self.cfg.degrade_policy == "slow":
            self.scale = max(self.cfg.min_chunk_clock_scale, budget / est)
        else:
            self.scale = 1.0  # "hold": stop-and-go at the end of each committed prefix
        self.scheduler.clock.scale = self.scale

    # ------------------------------------------------------------------ status
    def status(self, now: float) -> StatusSnapshot:
        s = self.scheduler
        ch = s.chunk
        return StatusSnapshot(
            stamp=now, mode=self.mode(now), instruction=self.instruction,
            episode_id=self.episode_id, dry_run=self.cfg.dry_run, estop=self.estop,
            chunk_id=ch.chunk_id if ch else 0, chunk_step=max(0, s.index()) if ch else 0,
            chunks_received=self.chunks_received, chunks_dropped=s.chunks_dropped,
            actions_dropped=s.actions_dropped, commands_published=self.commands_published,
            clamps_total=self.motion.clamps_total,
            preprocess_latency_p50=self.lat_pre.percentile(50),
            preprocess_latency_p99=self.lat_pre.percentile(99),
            inference_latency_p50=self.lat_inf.percentile(50),
            inference_latency_p99=self.lat_inf.percentile(99),
            end_to_end_latency_p50=self.lat_e2e.percentile(50),
            end_to_end_latency_p99=self.lat_e2e.percentile(99),
            faults=tuple(self.faults(now)), chunk_clock_scale=self.scale,
            control_period_p50=self.period.percentile(50),
            control_period_p99=self.period.percentile(99),
            control_period_max=self.period.percentile(100),
            obs_to_chunk_p50=self.lat_obs_chunk.percentile(50),
            obs_to_chunk_p99=self.lat_obs_chunk.percentile(99),
            worker_state=self.worker.worker.state if self.worker.worker else "restarting",
            worker_restarts=self.worker.restarts,
            fault_details={k: v for k, v in self._details.items()},
            counters={**self.motion.counters(),
                      **{f"rejected.{k}": v for k, v in self.buffer.rejected_by_code.items()}})

"""Mode, faults and the status snapshot, read from the stages (never written to them)."""

from __future__ import annotations

from xr1_policy_node.runtime.command_stage import CommandStage
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.episode import Episode
from xr1_policy_node.runtime.faults import FaultBook
from xr1_policy_node.runtime.inference_loop import InferenceLoop
from xr1_policy_node.runtime.modes import Mode, StatusSnapshot
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import ObservationBuffer
from xr1_policy_node.runtime.protocols import ChunkSource, WorkerHandle
from xr1_policy_node.runtime.scheduler import ChunkScheduler
from xr1_policy_node.runtime.stats import LatencyTrace, LatencyWindow
from xr1_policy_node.runtime.tick_clock import TickClock

_UNTIMED = LatencyWindow(1)  # no samples: its percentiles are NaN


class StatusReport:
    """``source`` is where chunks come from (a ChunkSource): the InferenceLoop, or the
    executor role's ChunkIntake. Both count what they received and dropped, time observation
    -> chunk and say how the chunk clock runs (scale, over_budget); only the InferenceLoop
    times the model (preprocess, inference: NaN in the status of the executor role, whose
    inference node reports them)."""

    def __init__(self, buffer: ObservationBuffer, book: FaultBook, scheduler: ChunkScheduler,
                 source: ChunkSource, command_stage: CommandStage, motion: MotionStage,
                 supervisor: WorkerHandle,
                 trace: LatencyTrace, clock: TickClock) -> None:
        self.buffer, self.book, self.scheduler, self.source = buffer, book, scheduler, source
        self.command_stage, self.motion, self.supervisor = command_stage, motion, supervisor
        self.trace, self.clock = trace, clock

    def hold_faults(self, now: float) -> list[str]:
        """What holds the robot now: stale inputs and latched faults."""
        return [f for f in self.buffer.faults(now) if f.startswith("stale:")] + self.book.latched()

    def mode(self, now: float, estop: bool, active: bool) -> Mode:
        if estop:
            return Mode.ESTOP
        if self.hold_faults(now):
            return Mode.HOLDING
        if not active:
            return Mode.IDLE
        if self.scheduler.chunk is None:
            return Mode.WAITING
        if self.scheduler.frozen() or self._late():
            return Mode.DEGRADED
        return Mode.RUNNING

    def faults(self, now: float, estop: bool) -> list[str]:
        out = list(self.buffer.faults(now)) + self.book.latched() + self.book.events(now)
        if self.source.over_budget:
            out.append("latency_over_budget")
        if estop:
            out.append("estop")
        return sorted(set(out))

    def _late(self) -> bool:
        return self.source.scale < 1.0 or self.source.over_budget

    def snapshot(self, now: float, cfg: NodeConfig, episode: Episode, estop: bool) -> StatusSnapshot:
        s, src, period = self.scheduler, self.source, self.clock.period
        ch = s.chunk
        pre, inf = ((src.lat_pre, src.lat_inf) if isinstance(src, InferenceLoop)
                    else (_UNTIMED, _UNTIMED))
        e2e = self.command_stage.lat_e2e
        return StatusSnapshot(
            stamp=now, mode=self.mode(now, estop, episode.active),
            instruction=episode.instruction, episode_id=episode.id, dry_run=cfg.dry_run,
            estop=estop, chunk_id=ch.chunk_id if ch else 0,
            chunk_step=max(0, s.index()) if ch else 0,
            chunks_received=src.received, chunks_dropped=s.chunks_dropped + src.dropped,
            actions_dropped=s.actions_dropped,
            commands_published=self.command_stage.commands_published,
            clamps_total=self.motion.clamps_total,
            preprocess_latency_p50=pre.percentile(50), preprocess_latency_p99=pre.percentile(99),
            inference_latency_p50=inf.percentile(50), inference_latency_p99=inf.percentile(99),
            end_to_end_latency_p50=e2e.percentile(50), end_to_end_latency_p99=e2e.percentile(99),
            faults=tuple(self.faults(now, estop)), chunk_clock_scale=src.scale,
            control_period_p50=period.percentile(50), control_period_p99=period.percentile(99),
            control_period_max=period.percentile(100),
            obs_to_chunk_p50=src.lat_obs_chunk.percentile(50),
            obs_to_chunk_p99=src.lat_obs_chunk.percentile(99),
            worker_state=self.supervisor.state, worker_restarts=self.supervisor.restarts,
            fault_details=self.book.details(), latency_stages=self.trace.percentiles(),
            counters={**self.motion.counters(),
                      **{f"rejected.{k}": v for k, v in self.buffer.rejected_by_code.items()}})

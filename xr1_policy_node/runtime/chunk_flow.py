"""ChunkFlow: what an answer of the worker does to the running motion.

A fault latches (and the chunk is dropped); a good chunk is spliced into the scheduler, or,
when its joint plan is still short of the step due now, waits for the rest of the plan; the
rest of a plan completes the chunk it belongs to, running or waiting. Accepted chunks of the
combined and inference roles are kept for /xr1/action_chunk.
"""

from __future__ import annotations

from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.command_stage import CommandStage
from xr1_policy_node.runtime.faults import MODEL_FAULTS, FaultBook
from xr1_policy_node.runtime.inference_loop import Taken
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.scheduler import ChunkScheduler
from xr1_policy_node.runtime.stats import LatencyTrace


class ChunkFlow:
    def __init__(self, scheduler: ChunkScheduler, command_stage: CommandStage,
                 motion: MotionStage, book: FaultBook, trace: LatencyTrace, drives: bool, publishes: bool) -> None:
        self.scheduler, self.command_stage, self.motion = scheduler, command_stage, motion
        self.book, self.trace = book, trace
        self.drives = drives  # the command stage follows accepted chunks
        self.publishes = publishes  # accepted chunks go out on /xr1/action_chunk
        self.published: list[Chunk] = []
        self._waiting_for_rest: Chunk | None = None  # taken, its plan short of the due step

    def take(self, taken: Taken, wanted: bool, clock_scale: float, now: float) -> None:
        """``wanted``: an episode runs, nothing holds the robot (else good chunks are
        counted as dropped)."""
        if taken.error in MODEL_FAULTS:
            self.book.latch(taken.error, taken.detail)
            self.drop()
            return
        if taken.error:  # the observation was lost in the worker (frame_lost): retried
            self.book.event(taken.error, taken.detail, now)
            return
        if taken.dropped:
            self.scheduler.count_dropped()
        if taken.rest is not None:
            self._complete_plan(taken.rest_of, taken.rest, wanted, now)
            return
        if taken.chunk is None:
            return
        self.book.clear_model_faults()  # a good answer: the model works again
        chunk = taken.chunk
        self.scheduler.set_clock_scale(clock_scale)
        if not wanted:
            self.scheduler.count_dropped()
            return
        if (chunk.planned and chunk.planned_steps < chunk.horizon
                and self.scheduler.due_index(chunk) >= chunk.planned_steps - 1):
            # Its plan does not reach the step due now: wait for the rest (the motion runs on
            # the current chunk meanwhile), then splice it in.
            self._waiting_for_rest = chunk
            return
        self._accept(chunk, now)

    def drop(self) -> None:
        """The running chunk and any chunk waiting for its plan are void."""
        self.scheduler.drop()
        self.command_stage.forget_chunk()
        self._waiting_for_rest = None

    def take_published(self) -> list[Chunk]:
        out, self.published = self.published, []
        return out

    def _complete_plan(self, chunk_id: int, rest, wanted: bool, now: float) -> None:
        if self.scheduler.complete_plan(chunk_id, rest.positions, rest.clamps):
            self.motion.count_clamps(rest.clamps)  # the accepted part's were counted already
            return
        waiting, self._waiting_for_rest = self._waiting_for_rest, None
        if waiting is not None and waiting.chunk_id == chunk_id:
            if not wanted:
                self.scheduler.count_dropped()
                return
            self._accept(waiting.with_rest(rest.positions, rest.clamps), now)

    def _accept(self, chunk: Chunk, now: float) -> None:
        if self.scheduler.accept(chunk, now):
            for stage, seconds in chunk.trace.items():
                self.trace.add(stage, seconds)
            if self.drives:
                self.command_stage.accepted(chunk)
            if self.publishes:
                self.published.append(chunk)

"""CommandStage (combined and executor roles): scheduler waypoints -> ruckig + safety guard ->
one Command per tick, holding when the controller says so.

It seeds the motion from the measured posture (at start, after a gap, after a reset or a
robot moved by hand) and measures when a chunk is first commanded (the end of its latency).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import ObservationBuffer
from xr1_policy_node.runtime.scheduler import ChunkScheduler
from xr1_policy_node.runtime.stats import LatencyTrace, LatencyWindow

RESYNC_DISTANCE = 0.1  # rad or m between measured and commanded: the robot was reset


@dataclass(frozen=True)
class Command:
    stamp: float
    positions: np.ndarray  # (n,) robot joint order; base entries are not commanded
    velocities: np.ndarray  # (n,)
    base_twist: np.ndarray  # (3,) vx, vy, wz in the base frame
    hold: bool  # a stop / hold command (e-stop, fault, idle)


class CommandStage:
    def __init__(self, cfg: NodeConfig, motion: MotionStage, scheduler: ChunkScheduler,
                 trace: LatencyTrace) -> None:
        self.cfg = cfg
        self.motion, self.scheduler, self.trace = motion, scheduler, trace
        self.lat_e2e = LatencyWindow(cfg.latency_window)  # oldest image -> first command
        self.commands_published = 0
        self.last_command: Command | None = None
        self._resync = True
        self._resync_after = -math.inf  # only a joint state received after this counts
        self._first_use: Chunk | None = None  # accepted, not yet commanded

    # ------------------------------------------------------------------ the measured state
    def resync_after(self, t: float) -> None:
        """Check where the robot is on the first joint state received after `t` (a new
        episode: a sim reset moves the robot without a gap in joint_states)."""
        self._resync, self._resync_after = True, t

    def void(self) -> None:
        """The last command means nothing any more (the clock jumped back: a restarted sim or
        robot may be anywhere): command nothing until a new state seeds the motion."""
        self.motion.unseed()
        self.resync_after(-math.inf)

    def follow_state(self, buffer: ObservationBuffer, now: float) -> bool:
        """Seed the motion from the measured state when needed. Returns True when it re-seeded
        a running motion (the robot is not where we commanded it: the chunk is void)."""
        if not buffer.state_fresh(now):
            self.resync_after(-math.inf)
            return False
        if not self._resync or buffer.state_received() < self._resync_after:
            return False
        self._resync = False
        # If the robot is no longer where we commanded it (restarted robot, a sim reset, moved
        # by hand), take the measured posture as the command: holding the old one would drive
        # it back there. After a mere delivery gap keep the smooth motion.
        q = buffer.latest_q()
        if self.motion.seeded and self.motion.distance(q) <= RESYNC_DISTANCE:
            return False
        self.motion.seed(q)
        return True

    @property
    def seeded(self) -> bool:
        return self.motion.seeded

    # ------------------------------------------------------------------ chunks
    def accepted(self, chunk: Chunk) -> None:
        self.motion.count_clamps(chunk.clamps)
        self._first_use = chunk

    def forget_chunk(self) -> None:
        self._first_use = None

    # ------------------------------------------------------------------ commands
    def run(self, now: float, steps: int) -> Command:
        """Follow the scheduler: a new waypoint when its index advances."""
        was_frozen = self.scheduler.frozen()
        wp = self.scheduler.next_waypoint()
        if wp is not None:
            self.motion.set_waypoint(wp)
            if self._first_use is not None:  # the first command that uses this chunk
                self.lat_e2e.add(now - self._first_use.image_stamp)
                self.trace.add("to_command", now - self._first_use.taken_at)
                self._first_use = None
        elif self.scheduler.frozen() and not was_frozen:
            self.motion.set_waypoint(self.scheduler.stop_waypoint())
        if self.scheduler.remaining() == 0:
            self.motion.stop_base()  # out of actions: the base must not keep driving
        return self._emit(now, self.motion.update(steps), hold=False)

    def hold(self, now: float, steps: int) -> Command:
        """Come to a smooth stop (ruckig) where the motion takes us."""
        self.motion.stop()
        return self._emit(now, self.motion.update(steps), hold=True)

    def at_rest(self) -> bool:
        return self.motion.at_rest()

    def stop_now(self, now: float, first: bool) -> Command:
        """E-stop: hold the last commanded position at zero velocity, from this tick on."""
        if first:
            self.motion.freeze()
        return self.estop_hold(now)

    def estop_hold(self, now: float) -> Command:
        return self._emit(now, self.motion.hold_command(), hold=True)

    def _emit(self, now: float, out, hold: bool) -> Command:
        cmd = Command(now, out.positions, out.velocities,
                      np.zeros(3) if hold else out.base_twist, hold)
        self.last_command = cmd
        if not self.cfg.dry_run:
            self.commands_published += 1
        return cmd

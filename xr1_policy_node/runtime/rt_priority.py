"""Thread priorities (not chunk scheduling: that is scheduler.py): SCHED_FIFO for the threads
the control tick depends on, normal for the rest. Linux schedules threads, so pid 0 below is the calling thread, and a thread or process
inherits the policy of the thread that starts it."""

from __future__ import annotations

import os


def request_fifo(priority: int) -> str:
    """SCHED_FIFO at `priority` for the calling thread (0: leave it as it is). Returns why it
    was refused ("" when granted): it needs CAP_SYS_NICE or an rtprio limit."""
    if priority == 0:
        return ""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return ""
    except (OSError, AttributeError) as e:  # EPERM without the capability; not Linux
        return f"SCHED_FIFO {priority} refused: {e}"


def normal_scheduling() -> None:
    """Back to SCHED_OTHER for a thread that computes for long (inference): started from a
    SCHED_FIFO thread it would inherit that and starve the sim and everything else."""
    try:
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):  # not Linux
        pass

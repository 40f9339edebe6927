"""The viewer's default layout (a rerun blueprint): cameras on top, the robot with its planned
and executed EE paths in 3D, the timelines and the events below."""

from __future__ import annotations

import rerun.blueprint as rrb

from xr1_policy_node.viz.rerun_log import ARMS, CAMERA_KEYS, TIMELINE

FIXED_FRAME = "odom"  # REP-105: the frame the bridge's TF tree hangs from


def blueprint(fixed_frame: str = FIXED_FRAME, playing: bool = False) -> rrb.Blueprint:
    """`playing`: the time cursor plays the recording from its start, looping (a bag; the
    live viewer follows the newest data)."""
    cameras = rrb.Horizontal(*(rrb.Spatial2DView(name=key, origin=f"/cameras/{key}")
                               for key in CAMERA_KEYS), name="cameras")
    world = rrb.Spatial3DView(name=f"robot, planned and executed EE paths, in {fixed_frame}",
                              origin="/world")
    plots = rrb.Vertical(
        rrb.TimeSeriesView(name="gripper [m]", origin="/gripper"),
        rrb.TimeSeriesView(name="base twist (cmd_vel)", origin="/base"),
        rrb.TimeSeriesView(name="per-chunk inference latency [ms], prefix length",
                           origin="/chunks"),
        rrb.TimeSeriesView(name="status: latency p50 [ms], chunk-clock scale", origin="/status"),
        name="timelines")
    events = rrb.Vertical(rrb.TextLogView(name="events", origin="/events"),
                          rrb.TextDocumentView(name="plan", origin="/plan_label"),
                          row_shares=[3, 1])
    layout = rrb.Vertical(cameras, rrb.Horizontal(world, plots, events, column_shares=[3, 3, 2]),
                          row_shares=[2, 3])
    time_panel = rrb.TimePanel(timeline=TIMELINE, state="collapsed",
                               play_state="playing" if playing else "following",
                               loop_mode="all" if playing else None)
    return rrb.Blueprint(layout, time_panel, collapse_panels=True)


__all__ = ["ARMS", "FIXED_FRAME", "blueprint"]

"""The fleet evaluation's pieces that run without a sim: seed dealing and namespaced topics."""

from __future__ import annotations

import pytest


def test_seeds_must_deal_out_evenly_before_anything_starts(tmp_path):
    from xr1_policy_node.sim_loop.eval.fleet import FleetEvalOptions, evaluate_fleet

    with pytest.raises(ValueError, match="3 seeds do not deal out evenly to 2 robots"):
        evaluate_fleet(FleetEvalOptions(seeds=(0, 1, 2), log_dir=str(tmp_path)))
    assert FleetEvalOptions(robots=3).namespaces() == ["/robot1", "/robot2", "/robot3"]


def test_monitor_listens_and_publishes_under_its_namespace():
    from xr1_policy_node.sim_loop.eval.run import _Monitor

    mon = _Monitor("/robot7", "xr1/inference/status")
    try:
        subs = {s.topic_name for s in mon.node.subscriptions}
        pubs = {p.topic_name for p in mon.node.publishers}
    finally:
        mon.close()
    assert subs == {"/robot7/sim/task", "/robot7/sim/milestones", "/robot7/clock",
                    "/robot7/xr1/inference/status", "/robot7/sim/stats"}
    assert {"/robot7/sim/reset", "/robot7/instruction"} <= pubs

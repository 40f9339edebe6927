"""eval.flow_spread: sampled noise spreads the chunk, noise 0 does not, the served config is
put back afterwards."""

from __future__ import annotations

import numpy as np

from xr1_policy_node.sim_loop.eval.flow_spread import (
    _scenes,
    measure,
    per_entry_table,
    roughness,
    table,
)


def test_spread_is_measured_per_step_count_and_the_served_config_is_restored(tmp_path):
    from xr1_policy_node.model import Policy
    from xr1_policy_node.sim_loop.demo import make_tiny_checkpoint

    policy = Policy.from_checkpoint(make_tiny_checkpoint(str(tmp_path / "tiny")))
    served = policy.cfg
    scenes = _scenes("checkpoints/sim_small.yaml", [0], ("start", "lift"), settle_steps=5)
    rows = measure(policy, scenes, 3, [2, 5])
    assert [(r.seed, r.phase, r.steps) for r in rows] == [
        (0, "start", 2), (0, "start", 5), (0, "lift", 2), (0, "lift", 5)]
    # one scene per seed whatever the phase: the same cubes, the arm lifted from home
    (_, _, start, ins_a), (_, _, lift, ins_b) = _scenes("checkpoints/sim_small.yaml", [0],
                                                       ("start", "lift"), settle_steps=5)
    assert ins_a == ins_b and np.abs(start.state - lift.state).max() > 0.05
    for r in rows:
        figures = [r.std_all, r.std_first6, r.std_last6, r.mean_vs_noise0, r.noise0_abs]
        assert np.all(np.isfinite(figures)), r
        assert r.std_all > 0  # three noise seeds, three different chunks
        assert r.rough > 0 and np.isfinite(r.rough_noise0)
    assert policy.cfg == served and policy.model.cfg == served
    assert table(rows).count("\n") == 5
    from xr1_policy_node.kinematics import RobotDescription
    from xr1_policy_node.kinematics.names import ROBOT_YAML

    layout = RobotDescription.load(ROBOT_YAML).action_layout
    assert len(rows[0].per_dim_std) == max(e.stop for e in layout.entries)
    per_entry = per_entry_table(rows, layout)
    assert "left_ee_pos" in per_entry and per_entry.count("\n") == 5


def test_roughness_sees_jitter_between_actions_not_smooth_motion():
    t = np.linspace(0, 1, 30)[None, :, None]
    ramp = np.concatenate([0.03 * t, np.zeros_like(t)], axis=2)  # a straight move, one idle dim
    assert roughness(ramp) < 1e-12
    jitter = ramp + 0.001 * (-1.0) ** np.arange(30)[None, :, None] * np.array([1.0, 0.0])
    # +-1 mm alternating: second difference 4 mm on the moving dim; the idle one is left out
    assert np.isclose(roughness(jitter), 0.004)

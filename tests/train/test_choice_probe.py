"""The choice probe: its arm classifier (the arm whose EE deltas are larger is the moving
one), and probing bags that stop after a few frames."""

from pathlib import Path

import numpy as np
import pytest

from xr1_policy_node.recording.demo_format import bag_name, scene_of
from xr1_policy_node.train.choice_probe import (
    cube_figures,
    ee_position_slices,
    moving_arm,
    reach_figures,
)

ROOT = Path(__file__).resolve().parents[2]


def test_the_arm_with_the_larger_ee_deltas_is_the_moving_one():
    ee_pos = ee_position_slices()
    assert ee_pos == {"left": slice(0, 3), "right": slice(7, 10)}  # robot.yaml, layout v1
    chunk = np.zeros((30, 19))
    chunk[:, 7:10] = 0.002  # right arm creeps
    chunk[:, 6] = chunk[:, 13] = 0.04  # grippers (absolute) do not count
    assert moving_arm(chunk, ee_pos) == "right"
    chunk[:, 0:3] = -0.003  # left arm moves more, in any direction
    assert moving_arm(chunk, ee_pos) == "left"


def test_reach_figures_tell_a_reach_for_the_cube_from_a_reach_for_the_mean():
    rng = np.random.default_rng(0)
    expert = rng.normal(0.0, 0.05, (40, 3))
    arms = ["left"] * 20 + ["right"] * 20
    exact = reach_figures(arms, expert, expert)
    assert exact["left"]["error_mm"] == 0.0 and exact["left"]["r2"] == 1.0
    assert exact["right"]["blind_error_mm"] > 30  # the spread of where the cubes are
    mean = np.concatenate([np.repeat(expert[:20].mean(0, keepdims=True), 20, 0),
                           np.repeat(expert[20:].mean(0, keepdims=True), 20, 0)])
    blind = reach_figures(arms, mean, expert)
    for arm in ("left", "right"):
        assert blind[arm]["error_mm"] == pytest.approx(blind[arm]["blind_error_mm"])
        assert blind[arm]["r2"] == pytest.approx(0.0, abs=1e-9)


def test_cube_figures_tell_the_named_cube_from_the_other_one_per_side():
    assert scene_of("build/x/demo_020000_red/demo_020000_red_0.mcap") == "demo_020000"
    assert scene_of("build/x/demo_020000_red") == "demo_020000"  # a bag directory, as read
    assert scene_of("build/x/demo_003000/demo_003000_0.mcap") == "demo_003000"
    assert scene_of(f"build/x/{bag_name(20000, 'green')}") == bag_name(20000)  # the recorder's names
    red, green = np.array([0.1, 0, 0, 0, 0, 0]), np.array([0.0, 0.1, 0, 0, 0, 0])
    far_red, far_green = np.array([0, 0, 0, 0.1, 0, 0]), np.array([0, 0, 0, 0, 0.1, 0])
    rows = [  # one scene on one side, reached right; one on both sides, reached wrong
        ("s1", "red", "left", red + 0.01, red), ("s1", "green", "left", green, green),
        ("s2", "red", "left", far_green, far_red), ("s2", "green", "right", far_green, far_green),
        ("s3", "red", "left", red, red),  # no pair: not counted
    ]
    assert cube_figures(rows) == {"one side": (2, 2), "both sides": (1, 2)}


def test_probes_the_first_frame_of_a_bag_that_never_got_to_placed(tiny_demo):
    # The test recording stops after a few frames (like `data record --max-frames`): the
    # reader's success and length filters must not drop it, and it counts as held out.
    from xr1_policy_node.train.choice_probe import probe

    bag, _, spec = tiny_demo
    reach: list = []
    cubes: list = []
    counts = probe(str(ROOT / "checkpoints/xr1-small"), None, data=[str(bag)], reach=reach,
                   cubes=cubes)
    assert sum(counts.values()) == 1
    ((split, colour, expert, agree),) = counts
    [(arm, agrees, predicted, expert_end)] = reach
    assert (arm, agrees) == (expert, agree)
    assert predicted.shape == expert_end.shape == (3,) and np.all(np.isfinite(predicted))
    assert split == "val" and colour == spec.target and expert in ("left", "right")
    [(scene, cube_colour, cube_arm, both_pred, both_expert)] = cubes
    assert scene == scene_of(str(bag)) and scene != bag.parent.name
    assert (cube_colour, cube_arm) == (colour, expert)
    assert both_pred.shape == both_expert.shape == (6,)  # both arms' EE position deltas
    assert np.allclose(both_expert[:3] if expert == "left" else both_expert[3:], expert_end)

"""The choice probe: its arm classifier (the arm whose EE deltas are larger is the moving
one), and probing bags that stop after a few frames."""

from pathlib import Path

import numpy as np

from xr1_policy_node.train.choice_probe import ee_position_slices, moving_arm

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


def test_probes_the_first_frame_of_a_bag_that_never_got_to_placed(tiny_demo):
    # The test recording stops after a few frames (like `data record --max-frames`): the
    # reader's success and length filters must not drop it, and it counts as held out.
    from xr1_policy_node.train.choice_probe import probe

    bag, _, spec = tiny_demo
    counts = probe(str(ROOT / "checkpoints/xr1-small"), None, data=[str(bag)])
    assert sum(counts.values()) == 1
    ((split, colour, expert, _agree),) = counts
    assert split == "val" and colour == spec.target and expert in ("left", "right")

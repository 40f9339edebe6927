"""The choice probe's arm classifier: the arm whose EE deltas are larger is the moving one."""

import numpy as np

from xr1_policy_node.train.choice_probe import moving_arm


def test_the_arm_with_the_larger_ee_deltas_is_the_moving_one():
    chunk = np.zeros((30, 19))
    chunk[:, 7:10] = 0.002  # right arm creeps
    chunk[:, 6] = chunk[:, 13] = 0.04  # grippers (absolute) do not count
    assert moving_arm(chunk) == "right"
    chunk[:, 0:3] = -0.003  # left arm moves more, in any direction
    assert moving_arm(chunk) == "left"

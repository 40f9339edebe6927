"""Batch sampling: the first frames of each episode (where the cube is chosen) oversampled."""

import numpy as np
import pytest

from xr1_policy_node.train.loop import draw_probabilities


def test_uniform_unless_asked():
    ep = np.array([0, 0, 1, 1])
    assert draw_probabilities(ep, 0, 5.0) is None
    assert draw_probabilities(ep, 3, 1.0) is None


def test_first_frames_of_every_episode_weigh_more():
    ep = np.array([0, 0, 0, 0, 3, 3, 3, 7, 7])  # episodes are stored contiguously
    p = draw_probabilities(ep, 2, 3.0)
    assert p.sum() == pytest.approx(1.0)
    early = np.array([1, 1, 0, 0, 1, 1, 0, 1, 1], bool)
    assert np.allclose(p[early], 3 * p[~early][0]) and np.allclose(p[~early], p[~early][0])
    draws = np.random.default_rng(0).choice(ep.size, size=20000, p=p)
    assert np.mean(early[draws]) == pytest.approx(18 / 21, abs=0.02)


@pytest.mark.parametrize("weight", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_weight_is_an_error(weight):
    with pytest.raises(ValueError, match="early_weight"):
        draw_probabilities(np.array([0, 0, 1]), 1, weight)

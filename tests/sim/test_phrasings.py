"""Instruction phrasings: training and held-out sets, drawn per episode without moving cubes."""

from __future__ import annotations

import pytest

from sim_bridge.config import SimConfig
from sim_bridge.task import PHRASINGS, sample_episode
from xr1_policy_node.sim_loop.eval.run import EpisodeOutcome, by_phrasing, phrasing_of


def test_training_has_five_or_more_phrasings_and_heldout_ones_are_never_among_them():
    assert len(PHRASINGS["train"]) >= 5 and len(PHRASINGS["heldout"]) >= 2
    assert not set(PHRASINGS["heldout"]) & set(PHRASINGS["train"])
    assert any("block" in p for p in PHRASINGS["train"]) and any("cube" in p for p in PHRASINGS["train"])


@pytest.mark.parametrize("phrasings", ["train", "heldout", "all"])
def test_the_phrasing_changes_the_words_only(phrasings):
    cfg, canon = SimConfig(phrasings=phrasings), SimConfig()
    used = set()
    for seed in range(60):
        a, b = sample_episode(cfg, 0, seed), sample_episode(canon, 0, seed)
        assert (a.cubes, a.bin_xy, a.target) == (b.cubes, b.bin_xy, b.target)
        assert a.target in a.instruction.split(" ")
        used.add(phrasing_of(a.instruction))
        assert sample_episode(cfg, 0, seed).instruction == a.instruction  # deterministic
    assert used == set(PHRASINGS[phrasings])  # 60 draws cover every template


def test_an_unknown_phrasing_set_is_a_clear_error():
    with pytest.raises(ValueError, match="phrasings must be one of"):
        SimConfig(phrasings="shakespeare")


def test_eval_reports_success_per_phrasing_and_marks_the_unseen_ones():
    def outcome(instruction, success):
        return EpisodeOutcome(0, "red", instruction, success, {}, 1.0, {})

    rows = by_phrasing([outcome("bin the red block", True), outcome("bin the green block", False),
                        outcome("put the red cube in the bin", True)])
    assert rows["bin the {c} block"] == {"episodes": 2, "success": 1, "in_training": False}
    assert rows["put the {c} cube in the bin"]["in_training"]

"""Format-1 checkpoints (xr1's earlier DiT) are still served, never written or trained."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from xr1_policy_node.model.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from xr1_policy_node.model.policy import Policy
from xr1_policy_node.model.prompt import Preprocessor
from xr1_policy_node.model.train import TrainBatch, Trainer

from .conftest import make_obs

SMALL = Path(__file__).resolve().parents[2] / "checkpoints/xr1-small"


def test_the_committed_checkpoint_is_served_by_the_earlier_dit():
    policy = Policy.from_checkpoint(SMALL)
    assert policy.cfg.legacy_dit and type(policy.model.action_expert).__name__ == "LegacyActionExpert"
    obs = make_obs(policy.cfg, 0)
    a = policy.infer(obs, "put the red cube in the bin").actions
    b = policy.infer(obs, "put the red cube in the bin", prefix=a[:5]).actions
    assert a.shape == (30, 19) and np.all(np.isfinite(a)) and np.array_equal(b[:5], a[:5])


def test_format_1_is_never_written_or_trained(tmp_path):
    model, norm, tok = load_checkpoint(SMALL)
    with pytest.raises(CheckpointError, match="never written"):
        save_checkpoint(tmp_path / "out", model, norm, tok)
    trainer = Trainer(model, Preprocessor(model.cfg, tok), norm)
    obs = make_obs(model.cfg, 1)
    with pytest.raises(ValueError, match="served, not trained"):
        trainer.losses(TrainBatch([obs], ["go"], np.zeros((1, 30, 19), np.float32)))


def test_a_format_that_disagrees_with_its_dit_is_refused(tmp_path):
    d = tmp_path / "ckpt"
    shutil.copytree(SMALL, d)
    doc = json.loads((d / "config.json").read_text())
    doc["format_version"] = 2  # says release DiT, but the config is the earlier one
    (d / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="does not match its DiT config"):
        load_checkpoint(d)

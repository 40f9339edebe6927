"""A checkpoint records the action rate it was trained at (XR1Config.action_rate_hz, 0 when
unknown); the node warns once, naming both rates, when its chunk_rate_hz differs from a known
one, and says nothing for an unknown rate (older and converted release checkpoints)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from xr1_policy_node.node_base import ServingNode, rate_mismatch
from xr1_policy_node.runtime.config import NodeConfig

ROOT = Path(__file__).resolve().parents[2]


def test_a_known_rate_that_differs_is_named_and_an_unknown_one_is_not():
    assert rate_mismatch(30.0, 0.0) == ""  # unknown: older and converted checkpoints
    assert rate_mismatch(30.0, 30.0) == "" and rate_mismatch(30.0, 30.0000001) == ""
    why = rate_mismatch(30.0, 10.0)
    assert "chunk_rate_hz 30 Hz" in why and "10 Hz" in why and "3.00x" in why
    assert "chunk_rate_hz=10" in why  # the fix
    assert rate_mismatch(15.0, 30.0) and rate_mismatch(30.0, float("nan")) == ""


class _Log:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)


def _node(chunk_rate_hz: float):
    log = _Log()
    stub = SimpleNamespace(cfg=NodeConfig(chunk_rate_hz=chunk_rate_hz), _rate_checked=False,
                           get_logger=lambda: log)
    return stub, log


def test_the_node_warns_once_when_the_worker_reports_a_different_rate():
    node, log = _node(30.0)
    ServingNode.check_action_rate(node, {})  # the worker is not ready yet: nothing known
    assert log.warnings == [] and not node._rate_checked
    ServingNode.check_action_rate(node, {"horizon": 30, "action_rate_hz": 10.0})
    ServingNode.check_action_rate(node, {"horizon": 30, "action_rate_hz": 10.0})
    assert len(log.warnings) == 1 and "10 Hz" in log.warnings[0]
    for info in ({"horizon": 30}, {"horizon": 30, "action_rate_hz": 0.0},
                 {"horizon": 30, "action_rate_hz": 30.0}):
        node, log = _node(30.0)
        ServingNode.check_action_rate(node, info)
        assert log.warnings == [] and node._rate_checked


def test_the_config_records_the_rate_and_older_configs_load_with_unknown():
    from xr1_policy_node.model.checkpoint import load_config
    from xr1_policy_node.model.config import ConfigError, XR1Config

    old = load_config(ROOT / "checkpoints/xr1-small-full")  # written before the field
    assert old.action_rate_hz == 0.0
    cfg = old.replace(action_rate_hz=30.0)
    assert XR1Config.from_dict(json.loads(json.dumps(cfg.to_dict()))).action_rate_hz == 30.0
    with pytest.raises(ConfigError, match="action_rate_hz"):
        old.replace(action_rate_hz=-1.0)


def test_the_data_rate_reaches_the_sample_arrays(tmp_path):
    """The recordings' chunks say their step_dt; the trainer reads the rate from the arrays."""
    from xr1_policy_node.data.dataset import SampleArrays, load_cache, save_cache

    arrays = SampleArrays(images={}, states=np.zeros((2, 3), np.float32),
                          actions=np.zeros((2, 4, 5), np.float32),
                          action_mask=np.ones(5, bool), episode=np.zeros(2, np.int32),
                          instructions=["x"], sources=["a"], action_rate_hz=30.0)
    back, _ = load_cache(save_cache(arrays, tmp_path))
    assert back.action_rate_hz == 30.0
    index = tmp_path / "index.json"
    doc = json.loads(index.read_text())
    del doc["action_rate_hz"]  # a cache written before the field
    index.write_text(json.dumps(doc))
    assert load_cache(tmp_path)[0].action_rate_hz == 0.0

"""The committed checkpoint is served with the node's defaults: the clean prefix and sampled
noise on, as the paper serves (issue #15 left no checkpoint-specific node params)."""

import json
from pathlib import Path

from xr1_msgs_py.params import load_params
from xr1_policy_node.eval.run import EvalOptions
from xr1_policy_node.runtime.config import NodeConfig

ROOT = Path(__file__).resolve().parents[2]


def test_the_committed_checkpoint_is_served_with_the_default_node_params():
    assert not (ROOT / "checkpoints/node_small.yaml").exists()
    assert EvalOptions(checkpoint="x").node_config == "config/node.yaml"
    node = load_params(ROOT / "config/node.yaml", "xr1_policy_node", NodeConfig)
    cfg = json.loads((ROOT / "checkpoints/xr1-small/config.json").read_text())["config"]
    # the node hands over up to 6 committed actions, and the checkpoint was trained on up to 6
    assert node.max_prefix_steps == 6 and cfg["max_prefix"] >= node.max_prefix_steps
    assert cfg["noise_scale"] == 1.0  # a sample of the flow, not its mean

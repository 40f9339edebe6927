"""The committed checkpoints are served with the node's defaults: the clean prefix and sampled
noise on, as the paper serves (issue #15 left no checkpoint-specific node params); the served
default is the full-task one, on the full task."""

import json
from pathlib import Path

import pytest

from xr1_msgs_py.params import load_params
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.sim_loop.eval.run import EvalOptions

ROOT = Path(__file__).resolve().parents[2]


def test_the_served_default_is_the_full_task_checkpoint_with_the_default_node_params():
    opt = EvalOptions()
    assert (opt.checkpoint, opt.sim_config, opt.node_config) == (
        "checkpoints/xr1-small-full", "config/sim.yaml", "config/node.yaml")
    assert (ROOT / opt.checkpoint / "model.safetensors").is_file()


@pytest.mark.parametrize("checkpoint", ["checkpoints/xr1-small-full", "checkpoints/xr1-small"])
def test_the_committed_checkpoints_are_served_with_the_default_node_params(checkpoint):
    assert not (ROOT / "checkpoints/node_small.yaml").exists()
    node = load_params(ROOT / "config/node.yaml", "xr1_policy_node", NodeConfig)
    cfg = json.loads((ROOT / checkpoint / "config.json").read_text())["config"]
    # the node hands over up to 6 committed actions, and the checkpoint was trained on up to 6
    assert node.max_prefix_steps == 6 and cfg["max_prefix"] >= node.max_prefix_steps
    assert cfg["noise_scale"] == 1.0  # a sample of the flow, not its mean

"""checkpoints/node_small.yaml is config/node.yaml with the prefix off, and stays so."""

import dataclasses
from pathlib import Path

from xr1_msgs_py.params import load_params
from xr1_policy_node.runtime.config import NodeConfig

ROOT = Path(__file__).resolve().parents[2]


def test_serving_params_differ_from_the_defaults_only_in_the_prefix():
    base = load_params(ROOT / "config/node.yaml", "xr1_policy_node", NodeConfig)
    small = load_params(ROOT / "checkpoints/node_small.yaml", "xr1_policy_node", NodeConfig)
    assert small.max_prefix_steps == 0 and base.max_prefix_steps > 0
    assert dataclasses.replace(small, max_prefix_steps=base.max_prefix_steps) == base

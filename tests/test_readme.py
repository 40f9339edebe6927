"""The README is what a new user reads first: its tables and commands must match the code."""

import re
import subprocess
import sys
from pathlib import Path

import yaml

from xr1_msgs_py import docs_tables, topics

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
# generated params table -> (the dataclass it documents, the params file it describes)
PARAM_TABLES = {
    "node_params": ("xr1_policy_node.runtime.config:NodeConfig", "config/node.yaml"),
    "sim_params": ("sim_bridge.config:SimConfig", "config/sim.yaml"),
}


def test_generated_tables_match_the_code():
    proc = subprocess.run([sys.executable, "-m", "xr1_msgs_py.docs_tables", str(README)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr


def test_every_documented_topic_is_a_default_of_the_stack():
    # Per-robot names are relative (a namespace moves them); /clock and /diagnostics global.
    documented = set(re.findall(r"^\| `(/?[\w/]+)` \| `(\w+/msg/\w+)` \|", README.read_text(), re.M))
    assert documented == set(topics.TYPES.items())


def test_params_files_set_only_documented_fields():
    text = README.read_text()
    assert docs_tables.blocks(text) == {"topics": "", **{n: c for n, (c, _) in PARAM_TABLES.items()}}
    for name, (cls, params_file) in PARAM_TABLES.items():
        block = text.split(f"<!-- BEGIN generated:{name} {cls} -->")[1].split("<!-- END")[0]
        documented = set(re.findall(r"^\| `(\w+)` \|", block, re.M))
        (node_section,) = yaml.safe_load((ROOT / params_file).read_text()).values()
        assert set(node_section["ros__parameters"]) <= documented, params_file


def test_the_two_user_commands_are_make_demo_and_make_test():
    first_block = README.read_text().split("```bash")[1].split("```")[0]
    commands = [line.split("#")[0].strip() for line in first_block.strip().splitlines()]
    assert commands == ["make demo", "make test"]
    ci = (ROOT / ".ci/run").read_text()
    assert re.search(r"^make test$", ci, re.M), ".ci/run must call the README's test command"

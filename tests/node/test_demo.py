"""The README's main job, `python -m xr1_policy_node.demo` (what `make demo` runs): the bridge
and the node as processes, the served checkpoint (checkpoints/xr1-small-full on config/sim.yaml),
the instruction sent with the topic CLI. Seed 0 succeeded in 3 of 3 demo runs here (session 23);
the demo gives it 60 s, where the evaluation's episodes get 25 s of sim time."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def test_demo_completes_the_task_and_exits_cleanly():
    out = subprocess.run([sys.executable, "-m", "xr1_policy_node.demo", "--seed", "0"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    text = out.stdout + out.stderr
    # The exit status too: a monitor thread left spinning at exit used to abort the process
    # (rc 134, "terminate called without an active exception") after a successful run.
    assert out.returncode == 0, text[-3000:]
    assert "terminate called" not in text, text[-3000:]
    summary = json.loads(text.split("[demo] summary: ", 1)[1].split("\n}", 1)[0] + "\n}")
    assert summary["task_success"] is True, summary
    assert summary["node_exit"] == 0 and summary["bridge_exit"] == 0, summary
    assert summary["commands_published"] > 100, summary

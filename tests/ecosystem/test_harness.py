"""xr1_policy_node.harness: children stop when their parent is stopped, however it ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PARENT = """
import sys, time
from pathlib import Path
from xr1_policy_node.harness import Children, exit_on_signals
exit_on_signals()
with Children(Path(sys.argv[1])) as kids:
    for name in ("a", "b"):
        kids.start(name, [sys.executable, "-c", "import time; time.sleep(300)"])
    print(" ".join(str(k.pid) for k in kids.started), flush=True)
    time.sleep(300)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


def _wait_gone(pids, timeout: float = 30.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def _children_of(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except FileNotFoundError:
        return []
    return [int(x) for x in text.split()]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_children_stop_when_the_parent_is_terminated_or_killed(tmp_path, sig):
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(tmp_path)], cwd=ROOT,
                              stdout=subprocess.PIPE, text=True)
    pids = [int(p) for p in parent.stdout.readline().split()]
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    # setpriv sets the parent-death signal, then execs the command: wait for the exec.
    deadline = time.monotonic() + 10
    while any(b"setpriv" in Path(f"/proc/{p}/cmdline").read_bytes() for p in pids):
        assert time.monotonic() < deadline
        time.sleep(0.05)
    parent.send_signal(sig)
    parent.wait(timeout=60)
    assert _wait_gone(pids) == [], "children outlived their parent"
    if sig == signal.SIGTERM:  # handled: a clean exit through the cleanup code
        assert parent.returncode == 128 + signal.SIGTERM
    assert (tmp_path / "a.log").exists() and (tmp_path / "b.log").exists()


def test_eval_stopped_by_sigterm_leaves_no_bridge_or_node(tmp_path):
    """The issue's case: `python -m xr1_policy_node.eval` killed with SIGTERM left its bridge
    and node running."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    ev = subprocess.Popen([sys.executable, "-m", "xr1_policy_node.eval", "--seeds", "0:1",
                           "--out", str(tmp_path / "eval")], cwd=ROOT, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while len(kids := _children_of(ev.pid)) < 2:
        assert ev.poll() is None and time.monotonic() < deadline, "eval never started its children"
        time.sleep(0.2)
    time.sleep(3.0)  # the bridge and node are starting up
    ev.send_signal(signal.SIGTERM)
    ev.wait(timeout=90)
    assert _wait_gone(kids) == [], "bridge or node outlived eval"

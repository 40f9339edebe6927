"""`python -m xr1_policy_node.viz` without a browser: what it logs (read back from the .rrd
with rerun's own dataframe API), a bag without the plan topics, a live graph that is empty and
one that a bag is played into, and a port in use."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from viz_bag import write_bag  # noqa: E402

from xr1_policy_node.harness import Child  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


def viz(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "xr1_policy_node.viz", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def entities(rrd: Path) -> set[str]:
    """Entity paths of the recording, as rerun's own CLI (in the wheel) prints its chunks."""
    out = subprocess.run([str(Path(PY).parent / "rerun"), "rrd", "print", str(rrd)],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    return set(re.findall(r" - (/\S*) - ", out))


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("bags")
    return write_bag(d / "with_plans", seconds=2.0), write_bag(d / "old", seconds=2.0,
                                                               plans=False)


def test_a_bag_logs_cameras_robot_plans_timelines_and_events(bags, tmp_path):
    out = tmp_path / "a.rrd"
    proc = viz("--bag", str(bags[0]), "--save", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "no plan topics" not in proc.stdout
    ents = entities(out)
    for e in ("/cameras/ego", "/cameras/left_wrist", "/cameras/right_wrist", "/world/robot",
              "/world/plan/left", "/world/plan/right", "/world/executed/left",
              "/world/markers/left/committed/0", "/world/markers/right/gripper/0",
              "/gripper/left/measured", "/gripper/right/commanded", "/base/cmd_vel/vx",
              "/chunks/inference_latency_ms", "/chunks/prefix_length",
              "/status/chunk_clock_scale", "/status/inference_latency_p50_ms", "/events"):
        assert e in ents, (e, sorted(ents))
    assert "/robot_description" in ents
    # the URDF's links by rerun's importer, moved by the TF edges; its visuals, not collisions
    assert "/world/robot_model/xr1_bimanual/visual_geometries/left_arm_link7/visual_0" in ents
    assert "/world/tf" in ents and "/world/tf_root" in ents
    assert not any("collision_geometries" in e for e in ents), sorted(ents)


def test_a_bad_robot_description_is_an_event_and_the_rest_is_drawn(tmp_path):
    import rerun as rr
    from std_msgs.msg import String

    from xr1_policy_node.viz.rerun_log import RerunLogger

    rec = rr.RecordingStream("bad_urdf")
    rec.save(str(tmp_path / "bad.rrd"))
    logger = RerunLogger(rec)
    for text in ("<robot name='x'><link", "<sdf/>", "<robot name='x'/>"):
        assert logger.log("robot_description", String(data=text), 0.0)
    assert logger.log("instruction", String(data="pick up the cube"), 0.1)
    rec.flush()
    del rec
    out = subprocess.run([str(Path(PY).parent / "rerun"), "rrd", "print", "-vvv",
                          str(tmp_path / "bad.rrd")], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    for why in ("not XML", "the root element is <sdf>", "it has no <link>"):
        assert f"robot description not drawn: {why}" in out
    assert "pick up the cube" in out and "robot_model" not in out


def test_a_bag_without_the_plan_topics_opens_with_what_it_has(bags, tmp_path):
    out = tmp_path / "old.rrd"
    proc = viz("--bag", str(bags[1]), "--save", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "no plan topics" in proc.stdout
    ents = entities(out)
    assert "/cameras/ego" in ents and "/chunks/prefix_length" in ents
    assert not any(e.startswith(("/world/plan", "/world/executed", "/world/markers"))
                   for e in ents)


def test_a_missing_bag_is_one_line(tmp_path):
    proc = viz("--bag", str(tmp_path / "nope"))
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "nope" in proc.stderr


def test_a_port_in_use_fails_in_one_line_naming_it(bags):
    with socket.socket() as s:
        s.bind(("0.0.0.0", 0))
        s.listen()
        port = s.getsockname()[1]
        proc = viz("--bag", str(bags[0]), "--port", str(port), timeout=60)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and f"port {port}" in line and "in use" in line, line


def test_live_with_nothing_yet_then_a_bag_played_into_the_graph(bags, tmp_path):
    """An empty graph: the viewer runs and logs nothing; a bag played into a namespace while it
    listens fills it (best effort subscriptions match the player's reliable publishers). The
    viewer says which topics it hears; once it has heard each one the test needs, Ctrl-C ends
    it and the recording holds them."""
    out = tmp_path / "live.rrd"
    # No --namespace: the bag's first message decides. A test that just ended leaves its
    # namespaced topics listed until their participants' leases expire; they must not.
    live = Child("viz", [PY, "-m", "xr1_policy_node.viz", "--live", "--duration", "120",
                         "--save", str(out)], tmp_path)
    needed = ("camera/ego/image_raw", "xr1/plan/left", "joint_states", "robot_description",
              "/tf", "/tf_static")
    try:
        deadline = time.monotonic() + 60
        while "viz: live" not in live.log():
            assert live.alive() and time.monotonic() < deadline, live.tail()
            time.sleep(0.2)
        time.sleep(3)  # nothing is published yet: the viewer waits
        assert live.alive() and "viz: receiving" not in live.log(), live.tail()
        # Looped: best effort drops what a subscription gets before it has matched the
        # player's writer (discovery on a loaded 2-core machine is slow and one-sided for a
        # while), and one pass of the bag is only 2 s.
        play = Child("play", [PY, "-m", "xr1_msgs_py", "bag", "play", str(bags[0]), "--loop",
                              "--wait-for-subscribers", "15"], tmp_path)
        try:
            deadline = time.monotonic() + 90
            while not all(f"viz: receiving {t}\n" in live.log() for t in needed):
                assert time.monotonic() < deadline, live.tail()
                assert live.alive() and play.alive(), live.tail() + play.tail()
                time.sleep(0.5)
            time.sleep(2.5)  # a whole pass more: every entity has its messages
        finally:
            play.stop()
    finally:
        rc = live.stop()
    assert rc == 0, live.tail()
    ents = entities(out)
    assert "/cameras/ego" in ents and "/world/plan/left" in ents, sorted(ents)
    assert "/world/robot" in ents and "/gripper/left/measured" in ents, sorted(ents)
    # the latched description, played once at the start, reached the late subscriber
    assert "/robot_description" in ents and "/world/tf_root" in ents, sorted(ents)
